"""Is a lookup table right for these tracks? Head and discretisation of a LUT vs a track sidecar.

A LUT is simulated for one head shape (semi-axes over the flagellum length) and one
discretisation. :func:`head_mismatch` compares the head a LUT was built for with what a track's
sidecar says about the cell (``species``, or head dimensions) and returns one message per
disagreement; :func:`check_tracks` also issues them as :class:`HeadMismatchWarning`.
:func:`lut_discretisation` reads a LUT's discretisation, filling the layout fields that tables
built before layouts existed do not record (they used the legacy layout).
"""
from __future__ import annotations

import math
import warnings

#: Layout of LUTs whose metadata predates the layout fields (cell-centre flagellum points,
#: equiangular head grid, area weights, per-part nearest-neighbour search).
LEGACY_LAYOUT = {"flag_points": "centres", "head_grid": "equiangular", "weights": "area",
                 "assignment": "per-part"}

#: Semi-axes [µm] and flagellum length [µm] of the simulator's head presets (the numbers of
#: ``sim.HEAD_PRESETS``; duplicated as data so that reading a LUT needs no simulator import).
_PRESET_RATIOS = {"human": ((1.6, 1.0, 2.0), 45.0), "sea_urchin": ((0.5, 0.5, 2.0), 42.0)}
_UNSTATED = ("", "synthetic", "simulation", "simulated", "unknown", "none")
_ALIASES = {"sea urchin": "sea_urchin", "sea-urchin": "sea_urchin", "urchin": "sea_urchin",
            "homo sapiens": "human", "arbacia punctulata": "sea_urchin",
            "strongylocentrotus purpuratus": "sea_urchin"}


class HeadMismatchWarning(UserWarning):
    """The tracks come from a cell whose head the lookup table was not built for."""


def _key(name) -> str | None:
    if name is None:
        return None
    k = " ".join(str(name).strip().lower().split())
    if k in _UNSTATED:
        return None
    return _ALIASES.get(k, k.replace(" ", "_").replace("-", "_"))


def lut_discretisation(meta: dict) -> dict:
    """The discretisation a LUT was built with, layout fields filled for older tables."""
    d = dict(meta.get("discretisation") or {})
    for k, v in LEGACY_LAYOUT.items():
        d.setdefault(k, v)
    return d


def lut_head(meta: dict) -> dict:
    """``{"species", "ratios"}`` of the head a LUT was built for: semi-axes over the flagellum
    length (a1, a2, a3); species from the metadata, else the preset whose ratios match."""
    h = meta.get("head") or {}
    ratios = tuple(float(h[k]) for k in ("a1", "a2", "a3")) if all(k in h for k in ("a1", "a2", "a3")) else None
    if ratios is None:  # built with the simulator's default head: the human preset
        (a, L) = _PRESET_RATIOS["human"]
        ratios = tuple(v / L for v in a)
    species = _key(h.get("species"))
    if species is None:
        species = next((name for name, (a, L) in _PRESET_RATIOS.items()
                        if all(math.isclose(r, v / L, rel_tol=1e-6) for r, v in zip(ratios, a))), None)
    return {"species": species, "ratios": ratios}


def track_head(meta: dict) -> dict:
    """What a track sidecar says about the head: ``species`` and semi-axis ratios (or None).

    Read from ``species`` (or ``simulation.head.species``) and from ``head`` /
    ``simulation.head``: either ``a1, a2, a3`` in flagellum lengths or ``semi_axes_um`` with
    ``flagellum_length_um``.
    """
    sim_meta: dict = meta["simulation"] if isinstance(meta.get("simulation"), dict) else {}
    head: dict = meta["head"] if isinstance(meta.get("head"), dict) else (sim_meta.get("head") or {})
    species = _key(meta.get("species") or head.get("species"))
    ratios = None
    if all(k in head for k in ("a1", "a2", "a3")):
        ratios = tuple(float(head[k]) for k in ("a1", "a2", "a3"))
    elif "semi_axes_um" in head:
        L = head.get("flagellum_length_um") or meta.get("flagellum_length_um")
        if L:
            ratios = tuple(float(v) / float(L) for v in head["semi_axes_um"])
    return {"species": species, "ratios": ratios}


def head_mismatch(track_meta: dict, lut_meta: dict, rtol: float = 0.05) -> list[str]:
    """Messages saying how the tracks' head differs from the LUT's (empty: consistent or unknown).

    Parameters
    ----------
    track_meta : dict
        Track sidecar (``Tracks.meta``).
    lut_meta : dict
        LUT provenance (``LUT.meta``).
    rtol : float
        Relative difference of a semi-axis ratio that counts as a different head.
    """
    t, lut = track_head(track_meta or {}), lut_head(lut_meta or {})
    out = []
    if t["species"] and lut["species"] and t["species"] != lut["species"]:
        out.append(f"the tracks' sidecar names species {t['species']!r} but the lookup table was built for a "
                   f"{lut['species']} head; build one with `spermtrack build-lut --head-preset {t['species']}`")
    elif t["species"] and lut["species"] is None:
        out.append(f"the tracks' sidecar names species {t['species']!r}; the lookup table's head (semi-axes "
                   f"{_fmt(lut['ratios'])} flagellum lengths) is not a named preset")
    if t["ratios"] is not None and lut["ratios"] is not None:
        bad = [i for i, (a, b) in enumerate(zip(t["ratios"], lut["ratios"])) if abs(a / b - 1) > rtol]
        if bad:
            out.append(f"head semi-axes / flagellum length of the tracks {_fmt(t['ratios'])} differ from the lookup "
                       f"table's {_fmt(lut['ratios'])} (axes {', '.join('a' + str(i + 1) for i in bad)} by more "
                       f"than {rtol:.0%})")
    return out


def check_tracks(track_meta: dict, lut_meta: dict, rtol: float = 0.05) -> list[str]:
    """:func:`head_mismatch`, each message also issued as a :class:`HeadMismatchWarning`."""
    msgs = head_mismatch(track_meta, lut_meta, rtol)
    for m in msgs:
        warnings.warn(m, HeadMismatchWarning, stacklevel=2)
    return msgs


def _fmt(r) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in r) + ")" if r is not None else "(unknown)"
