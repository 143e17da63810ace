"""Atlas of path modes: which waveforms swim which path (SR CR HR TR SS HL).

Draws

* ``mode_map.png``: the rule-based mode (spermtrack.classify.rule_mode, on a clean simulated
  track of each point) over the xyz-model (B, alpha) grid for k = 2 pi -- or every k with
  ``--all-k`` -- and over the kappa-model (kappa0, tau) grid, alpha and tau on a log axis (the
  planar beats alpha = 0 and tau = 0 in the first column);
* ``mode_gallery.png``: one simulated track per mode, in 3D and projected on the plane normal
  to its central axis.

Run (about 1 minute on 2 shared cores, 162 simulations; --all-k about 3 minutes)::

    python examples/mode_atlas.py --out out/mode_atlas --workers 2
    python examples/mode_atlas.py --from-library      # instant: the labels of the bundled training table

Lengths in the figures are in flagellum lengths (L).
"""
from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap

from spermtrack import Tracks
from spermtrack.classify import MODE_NAMES, MODES, path_features
from spermtrack.classify import _geometry as geo
from spermtrack.classify.library import Point, grid_points, label_point, simulate_point
from spermtrack.classify.model import load_training_table

COLOURS = {"SR": "#4c72b0", "CR": "#55a868", "HR": "#c44e52", "TR": "#8172b2", "SS": "#ccb974", "HL": "#64b5cd",
           "unclassified": "#bbbbbb"}
ORDER = MODES + ["unclassified"]


def _label(point: Point) -> dict:
    res = simulate_point(point)
    label, f = label_point(res)
    return {"model": point.model, "k": point.k, "asymmetry": point.asymmetry, "out_of_plane": point.out_of_plane,
            "label": label, "dT_rot_beats": res.exact.get("dT_rot_beats", np.inf)}


def label_grid(points, workers: int) -> pd.DataFrame:
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            return pd.DataFrame(list(ex.map(_label, points)))
    return pd.DataFrame([_label(p) for p in points])


def draw_map(ax, g: pd.DataFrame, title: str, asym_name: str, oop_name: str) -> None:
    asym = np.sort(g["asymmetry"].unique())
    oop = np.sort(g["out_of_plane"].unique())
    code = {m: i for i, m in enumerate(ORDER)}
    grid = np.full((len(asym), len(oop)), np.nan)
    for r in g.itertuples():
        grid[np.searchsorted(asym, r.asymmetry), np.searchsorted(oop, r.out_of_plane)] = code[r.label]
    ax.imshow(grid, origin="lower", aspect="auto", cmap=ListedColormap([COLOURS[m] for m in ORDER]),
              vmin=-0.5, vmax=len(ORDER) - 0.5, interpolation="nearest")
    for i in range(len(asym)):
        for j in range(len(oop)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, ORDER[int(grid[i, j])][:2], ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(oop)), ["0" if v == 0 else f"{v:.2g}" for v in oop], rotation=90, fontsize=7)
    ax.set_yticks(range(len(asym)), [f"{v:.2g}" for v in asym], fontsize=7)
    ax.set_xlabel(f"{oop_name} (log-spaced; first column planar)")
    ax.set_ylabel(asym_name)
    ax.set_title(title, fontsize=9)


def mode_map(labels: pd.DataFrame, out: Path) -> Path:
    panels = [(("xyz", k), f"xyz-model, k = {k / np.pi:.0f}π", "B", "α")
              for k in sorted(labels.loc[labels["model"] == "xyz", "k"].unique())]
    if (labels["model"] == "kappa").any():
        panels.append((("kappa", None), "κ-model, k = 2π", "κ0", "τ"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8), squeeze=False)
    for ax, ((model, k), title, a, o) in zip(axes[0], panels):
        g = labels[labels["model"] == model]
        if k is not None:
            g = g[np.isclose(g["k"], k)]
        draw_map(ax, g, title, a, o)
    handles = [plt.Rectangle((0, 0), 1, 1, color=COLOURS[m]) for m in MODES]
    fig.legend(handles, [f"{m}: {MODE_NAMES[m]}" for m in MODES], loc="lower center", ncol=3, fontsize=8,
               frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    path = out / "mode_map.png"
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def pick_examples(labels: pd.DataFrame) -> dict[str, Point]:
    """One grid point per mode: the middle one (in out-of-plane amplitude) of those with that label."""
    picks = {}
    for mode in MODES:
        g = labels[labels["label"] == mode].sort_values(["out_of_plane", "asymmetry"])
        if len(g):
            r = g.iloc[len(g) // 2]
            picks[mode] = Point(r["model"], float(r["asymmetry"]), float(r["out_of_plane"]), float(r["k"]))
    return picks


def gallery(picks: dict[str, Point], out: Path) -> Path:
    fig = plt.figure(figsize=(3.0 * len(picks), 6.2))
    for col, (mode, point) in enumerate(picks.items()):
        res = simulate_point(point)
        roll = abs(res.exact.get("roll_per_beat_deg") or 0.0)
        beats = 60.0 if mode == "SR" else float(np.clip(1.1 * 360 / max(roll, 1e-9), 20, 3000))  # ~one turn
        spb = 24 if beats <= 400 else 6
        df, meta = res.track_table(beats=beats, samples_per_beat=spb, track_id=mode)
        p = df[["x", "y", "z"]].to_numpy()
        feats = path_features(Tracks(df, {k: v for k, v in meta.items() if k != "simulation"})).iloc[0]
        tau, pu = geo.lowpass_resample(np.arange(len(p)) / spb, p, 24)
        screw = geo.fit_screw(pu, 24)
        ax3 = fig.add_subplot(2, len(picks), col + 1, projection="3d")
        ax3.plot(*p.T, lw=0.5, color=COLOURS[mode])
        ax3.set_title(f"{mode}: {MODE_NAMES[mode]}\n{point.name}\n{beats:.0f} beats", fontsize=7)
        ax3.tick_params(labelsize=5)
        ax2 = fig.add_subplot(2, len(picks), len(picks) + col + 1)
        xy = geo.projected(p, screw)
        ax2.plot(*xy.T, lw=0.4, color=COLOURS[mode])
        ax2.plot([0], [0], "k+", ms=6)
        lo, hi = np.minimum(xy.min(axis=0), 0), np.maximum(xy.max(axis=0), 0)
        mid, half = (lo + hi) / 2, 0.55 * max(np.max(hi - lo), 1e-9)
        ax2.set_xlim(mid[0] - half, mid[0] + half)  # square window with the axis (+) in view
        ax2.set_ylim(mid[1] - half, mid[1] + half)
        ax2.set_aspect("equal")
        ax2.set_title(f"normal to the axis; roll {feats['roll_deg_per_beat']:.3g}°/beat", fontsize=7)
        ax2.tick_params(labelsize=5)
        ax2.set_xlabel("L", fontsize=6)
    fig.tight_layout()
    path = out / "mode_gallery.png"
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/mode_atlas"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--n-asymmetry", type=int, default=6)
    ap.add_argument("--n-out-of-plane", type=int, default=12)
    ap.add_argument("--all-k", action="store_true", help="xyz maps for k = pi, 2 pi and 3 pi (3x the time)")
    ap.add_argument("--from-library", action="store_true", help="take the labels from the bundled training table")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    if args.from_library:
        table = load_training_table()
        labels = table[~table["augmented"].astype(bool)][["model", "k", "asymmetry", "out_of_plane", "label"]]
        if not args.all_k:
            labels = labels[(labels["model"] == "kappa") | np.isclose(labels["k"], 2 * np.pi)]
    else:
        ks = (np.pi, 2 * np.pi, 3 * np.pi) if args.all_k else (2 * np.pi,)
        labels = label_grid(grid_points(args.n_asymmetry, args.n_out_of_plane, ks=ks), args.workers)
    labels.to_csv(args.out / "mode_map.csv", index=False)
    print(f"labels: {len(labels)} points, {time.time() - t0:.0f} s")
    print(mode_map(labels, args.out))
    print(gallery(pick_examples(labels), args.out))
    print(f"done in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
