"""Atlas figures from a lookup table (matplotlib, Agg backend, PNG).

Every function takes a :class:`spermtrack.lut.LUT` (or its ``.data`` DataFrame, columns of
``data_schema/lut.schema.json``) and a model family, plots columns that are already in the
table -- nothing is recomputed here -- and returns the :class:`matplotlib.figure.Figure`.
:func:`save_atlas` writes them all as PNG files.

* :func:`plot_psi_vs_alpha`  psi1, psi2, psi3 against the out-of-plane amplitude for several
  asymmetries (the paper's Fig. 3 H-J analogue)
* :func:`plot_speed`         progressive speed over (alpha, B): map and curves
* :func:`plot_dT_rot`        orientation-orbit period dT_rot against alpha
* :func:`plot_casa_deviation_maps`  (2D - 3D) / 3D of each CASA parameter over (alpha, B)
* :func:`plot_mode_map`      path mode over (alpha, B), from a table with a ``mode`` column

Units: angles deg, speed L/beat (and um/s for the LUT's dimensional track), periods beats,
CASA deviations in percent.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

#: mode colours (order SR, CR, HR, TR, SS, HL)
MODE_COLOURS = {"SR": "#4daf4a", "CR": "#377eb8", "HR": "#984ea3", "TR": "#ff7f00", "SS": "#e41a1c",
                "HL": "#a65628", "unclassified": "#bbbbbb"}
CASA_DEVIATION_PARAMETERS = ("VCL", "VSL", "VAP", "LIN", "STR", "WOB", "ALH_mean", "BCF")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def lut_frame(lut) -> pd.DataFrame:
    """The LUT's DataFrame (accepts a ``LUT`` or a DataFrame), rows with ``status == "ok"``."""
    df = lut.data if hasattr(lut, "data") else pd.DataFrame(lut)
    if "status" in df.columns:
        df = df[df["status"] == "ok"]
    return df


def families(lut) -> list[str]:
    """Model families present (``xyz-kpi``, ``xyz-k2pi``, ``xyz-k3pi``, ``kappa``)."""
    return list(pd.unique(lut_frame(lut)["family"]))


def axis_names(df: pd.DataFrame) -> tuple[str, str]:
    """(asymmetry, out-of-plane) symbols of a family: ("B", "alpha") or ("kappa0", "tau")."""
    return ("kappa0", "tau") if (df["model"] == "kappa").all() else ("B", "alpha")


_LABELS = {"B": "asymmetry B", "alpha": "out-of-plane amplitude α", "kappa0": "curvature bias κ₀ (1/L)",
           "tau": "torsion τ (1/L)"}
_TITLES = {"xyz-kpi": "xyz-model, k = π", "xyz-k2pi": "xyz-model, k = 2π", "xyz-k3pi": "xyz-model, k = 3π",
           "kappa": "κ-model"}


def family_frame(lut, family: str) -> pd.DataFrame:
    """Rows of one family, sorted by asymmetry then out-of-plane parameter."""
    df = lut_frame(lut)
    d = df[df["family"] == family]
    if d.empty:
        raise ValueError(f"family {family!r} has no usable rows in this LUT (families: {families(lut)})")
    return d.sort_values(["asymmetry", "out_of_plane"]).reset_index(drop=True)


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around grid centres (geometric midpoints on a log axis)."""
    v = np.asarray(v, float)
    if len(v) == 1:
        return np.array([v[0] / 1.5, v[0] * 1.5]) if log else np.array([v[0] - 0.5, v[0] + 0.5])
    x = np.log(v) if log else v
    mid = 0.5 * (x[1:] + x[:-1])
    e = np.concatenate([[x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]])
    return np.exp(e) if log else e


def grid_values(d: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(asymmetry values, out-of-plane values, 2D array [asym, oop]) of one column of a family."""
    table = d.pivot_table(index="asymmetry", columns="out_of_plane", values=column, aggfunc="first", dropna=False)
    return table.index.to_numpy(float), table.columns.to_numpy(float), table.to_numpy(float)


def _log_oop(d: pd.DataFrame) -> bool:
    v = d["out_of_plane"].to_numpy(float)
    return bool((v > 0).all() and v.max() / v.min() > 20)


def _pick(values: np.ndarray, n: int) -> np.ndarray:
    values = np.unique(values)
    if len(values) <= n:
        return values
    return values[np.unique(np.round(np.linspace(0, len(values) - 1, n)).astype(int))]


def _curves(ax, d: pd.DataFrame, column: str, asym_values, cmap="viridis", scale: float = 1.0) -> None:
    from matplotlib import colormaps

    asym, oop = axis_names(d)
    cm = colormaps[cmap]
    for i, a in enumerate(asym_values):
        g = d[np.isclose(d["asymmetry"], a)].sort_values("out_of_plane")
        y = g[column].to_numpy(float) * scale
        ax.plot(g["out_of_plane"], np.where(np.isfinite(y), y, np.nan), "-o", ms=2.5, lw=1.3,
                color=cm(i / max(1, len(asym_values) - 1)), label=f"{asym} = {a:.3g}")
    ax.set_xlabel(_LABELS[oop])
    if _log_oop(d):
        ax.set_xscale("log")


def plot_psi_vs_alpha(lut, family: str = "xyz-k2pi", asymmetries: Sequence[float] | None = None, n_curves: int = 6):
    """psi1, psi2, psi3 (deg) against the out-of-plane parameter, one curve per asymmetry.

    The analogue of the paper's Fig. 3 H-J: symmetric beats (B = 0) keep psi1 = psi2 = 90 deg;
    asymmetry moves psi1 away from 90 deg, most at small alpha.
    """
    plt = _plt()
    d = family_frame(lut, family)
    values = np.asarray(asymmetries, float) if asymmetries is not None else _pick(d["asymmetry"].to_numpy(), n_curves)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True, sharex=True)
    for j, ax in enumerate(axes):
        _curves(ax, d, f"psi{j + 1}_deg", values)
        ax.set_ylabel(f"ψ{j + 1} = ⟨angle(ξ{j + 1}, n)⟩ (deg)")
        ax.axhline(90, color="0.7", lw=0.8, zorder=0)
        ax.set_title(f"ψ{j + 1}")
    axes[0].legend(fontsize=8, frameon=False)
    fig.suptitle(f"Tilt angles of the head axes to the precession axis: {_TITLES.get(family, family)}")
    return fig


def _map(ax, fig, d: pd.DataFrame, column: str, scale: float = 1.0, cmap: str = "viridis", centre: float | None = None,
         label: str = "", log_colour: bool = False):
    from matplotlib.colors import LogNorm, Normalize, TwoSlopeNorm

    asym, oop = axis_names(d)
    a, o, z = grid_values(d, column)
    z = z * scale
    z = np.where(np.isfinite(z), z, np.nan)
    norm: Normalize | None = None
    finite = z[np.isfinite(z)]
    if centre is not None and finite.size:
        lim = max(float(np.nanmax(np.abs(finite - centre))), 1e-12)
        norm = TwoSlopeNorm(vcenter=centre, vmin=centre - lim, vmax=centre + lim)
    elif log_colour and finite.size and (finite > 0).all():
        norm = LogNorm(vmin=finite.min(), vmax=finite.max())
    mesh = ax.pcolormesh(_edges(o, _log_oop(d)), _edges(a, False), np.ma.masked_invalid(z), cmap=cmap, norm=norm,
                         shading="flat")
    if _log_oop(d):
        ax.set_xscale("log")
    ax.set_xlabel(_LABELS[oop])
    ax.set_ylabel(_LABELS[asym])
    fig.colorbar(mesh, ax=ax, label=label)
    return mesh


def plot_speed(lut, family: str = "xyz-k2pi", n_curves: int = 6):
    """Progressive speed (L/beat) over (alpha, B) as a map, and against alpha for several B."""
    plt = _plt()
    d = family_frame(lut, family)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    _map(ax0, fig, d, "progressive_speed", label="progressive speed (L/beat)")
    _curves(ax1, d, "progressive_speed", _pick(d["asymmetry"].to_numpy(), n_curves))
    ax1.set_ylabel("progressive speed (L/beat)")
    ax1.legend(fontsize=8, frameon=False)
    fig.suptitle(f"Progressive speed along the central axis: {_TITLES.get(family, family)}")
    return fig


def plot_dT_rot(lut, family: str = "xyz-k2pi", n_curves: int = 6):
    """Orientation-orbit period dT_rot (beats) against alpha; no rotation (inf) is left out."""
    plt = _plt()
    d = family_frame(lut, family)
    fig, ax = plt.subplots(figsize=(6, 4.2), constrained_layout=True)
    _curves(ax, d, "dT_rot_beats", _pick(d["asymmetry"].to_numpy(), n_curves))
    ax.set_yscale("log")
    ax.set_ylabel("ΔT_rot (beats per orbit of the head axes)")
    ax.legend(fontsize=8, frameon=False)
    ax.set_title(f"Orientation-orbit period: {_TITLES.get(family, family)}")
    return fig


def plot_casa_deviation_maps(lut, family: str = "xyz-k2pi", parameters: Sequence[str] = CASA_DEVIATION_PARAMETERS):
    """(2D - 3D) / 3D in percent of each CASA parameter over (alpha, B), from ``casa_P_dev``."""
    plt = _plt()
    d = family_frame(lut, family)
    present = [p for p in parameters if f"casa_{p}_dev" in d.columns and d[f"casa_{p}_dev"].notna().any()]
    if not present:
        raise ValueError(f"the LUT has no CASA deviation columns (casa_P_dev) for family {family!r}")
    ncol = min(4, len(present))
    nrow = int(np.ceil(len(present) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), constrained_layout=True, squeeze=False)
    for ax, p in zip(axes.flat, present):
        _map(ax, fig, d, f"casa_{p}_dev", scale=100.0, cmap="RdBu_r", centre=0.0, label="(2D − 3D)/3D (%)")
        ax.set_title(p)
    for ax in list(axes.flat)[len(present):]:
        ax.set_visible(False)
    fig.suptitle(f"2D CASA (xy projection) against 3D: {_TITLES.get(family, family)}")
    return fig


def plot_mode_map(table: pd.DataFrame, family: str | None = None, title: str | None = None):
    """Path mode (SR CR HR TR SS HL) over (out-of-plane, asymmetry).

    Parameters
    ----------
    table : DataFrame
        One row per grid point with ``asymmetry``, ``out_of_plane``, ``mode`` (and ``model`` /
        ``family`` as in a LUT; optional ``mode_confidence`` shades the cells).
    family : str, optional
        Restrict to one family.
    """
    plt = _plt()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    d = table if family is None else table[table["family"] == family]
    if d.empty or "mode" not in d.columns:
        raise ValueError("plot_mode_map needs rows with asymmetry, out_of_plane and mode columns")
    d = d.sort_values(["asymmetry", "out_of_plane"])
    modes = [m for m in MODE_COLOURS if m in set(d["mode"])] + sorted(set(d["mode"]) - set(MODE_COLOURS))
    code = {m: i for i, m in enumerate(modes)}
    d = d.assign(_code=d["mode"].map(code).astype(float))
    a, o, z = grid_values(d, "_code")
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    cmap = ListedColormap([MODE_COLOURS.get(m, "#999999") for m in modes])
    log = _log_oop(d)
    ax.pcolormesh(_edges(o, log), _edges(a, False), np.ma.masked_invalid(z), cmap=cmap, vmin=-0.5,
                  vmax=len(modes) - 0.5, shading="flat")
    if "mode_confidence" in d.columns:
        _, _, c = grid_values(d, "mode_confidence")
        shade = np.zeros(c.shape + (4,))
        shade[..., 3] = 0.6 * (1 - np.clip(np.nan_to_num(c, nan=0.0), 0, 1))  # white veil where unsure
        shade[..., :3] = 1.0
        ax.pcolormesh(_edges(o, log), _edges(a, False), shade, shading="flat")
    if log:
        ax.set_xscale("log")
    asym, oop = axis_names(d) if "model" in d.columns else ("B", "alpha")
    ax.set_xlabel(_LABELS[oop])
    ax.set_ylabel(_LABELS[asym])
    ax.legend(handles=[Patch(color=MODE_COLOURS.get(m, "#999999"), label=m) for m in modes], loc="upper left",
              bbox_to_anchor=(1.01, 1), frameon=False, title="path mode")
    ax.set_title(title or f"Path modes{': ' + _TITLES.get(family, family) if family else ''}")
    return fig


def save_figure(fig, path: str | Path, dpi: int = 150) -> Path:
    """Write ``fig`` as PNG and close it."""
    plt = _plt()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def save_atlas(lut, outdir: str | Path, families_: Sequence[str] | None = None,
               modes: pd.DataFrame | None = None, dpi: int = 150) -> pd.DataFrame:
    """Write every atlas figure for every family as PNG into ``outdir``.

    Returns a table ``figure, family, path, status`` ("ok" or why it was not drawn); one figure
    that cannot be drawn (e.g. no CASA columns) never stops the others.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    fams = list(families_) if families_ is not None else families(lut)
    jobs = []
    for fam in fams:
        jobs += [("psi_vs_alpha", fam, lambda f=fam: plot_psi_vs_alpha(lut, f)),
                 ("progressive_speed", fam, lambda f=fam: plot_speed(lut, f)),
                 ("dT_rot", fam, lambda f=fam: plot_dT_rot(lut, f)),
                 ("casa_deviation", fam, lambda f=fam: plot_casa_deviation_maps(lut, f))]
        if modes is not None and "family" in modes.columns and (modes["family"] == fam).any():
            jobs.append(("mode_map", fam, lambda f=fam: plot_mode_map(modes, f)))
    rows = []
    for name, fam, make in jobs:
        path = outdir / f"{name}_{fam}.png"
        try:
            save_figure(make(), path, dpi)
            rows.append({"figure": name, "family": fam, "path": str(path), "status": "ok"})
        except Exception as exc:  # report, go on with the other figures
            rows.append({"figure": name, "family": fam, "path": "", "status": f"{type(exc).__name__}: {exc}"})
    return pd.DataFrame(rows, columns=["figure", "family", "path", "status"])
