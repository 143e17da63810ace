"""Motile, immotile or drifting: recognise cells that do not swim, so that CASA does not grade them.

A cell **beats** when its flagellum changes shape (with a centreline: the RMS over time and over
the proximal ``BEAT_ARC_UM`` of the trace of the centreline relative to its first point, after
removing its time average, is at least ``BEAT_MIN_UM``) or, for head-only tracks, when the head
wiggles laterally (RMS of the x-y positions about their 0.1 s moving average at least
``HEAD_WIGGLE_MIN_UM``; z is left out because multifocal z is the noisiest coordinate).

* ``"motile"``: it beats -- or, for a head-only track whose lateral wiggle is below the floor
  (a small-amplitude beat, or too few frames per beat to see it), the head spins (the body axis
  that spins, xi1 with full orientation or xi3 alone, wanders more than ``HEAD_SPIN_MIN_DEG``
  RMS about its mean direction) or the cell moves at ``DRIFT_MAX_UM_S`` or more in 3D while
  spinning; a head track is called immotile only on positive evidence of no beat and no spin;
* ``"immotile"``: no beat and net x-y drift below ``DRIFT_MAX_UM_S`` -- whatever it does along
  the optical axis (an immotile cell seen during a z scan moves along z only);
* ``"drifting"``: no beat, but carried sideways at ``DRIFT_MAX_UM_S`` or more (flow);
* ``"unknown"``: the track is not in um and s, or shorter than ``MIN_DURATION_S``.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from scipy.ndimage import uniform_filter1d

from ..tracks import Tracks

BEAT_MIN_UM = 1.0
BEAT_ARC_UM = 20.0
HEAD_WIGGLE_MIN_UM = 0.5
HEAD_SPIN_MIN_DEG = 20.0
DRIFT_MAX_UM_S = 5.0
MIN_DURATION_S = 0.1
STATES = ("motile", "immotile", "drifting", "unknown")


def _shape_rms(cl: pd.DataFrame) -> float:
    """RMS shape change (um) of the proximal trace relative to its first point."""
    grid = np.arange(0.5, BEAT_ARC_UM + 1e-9, 0.5)
    t, s = cl["t"].to_numpy(float), cl["s"].to_numpy(float)
    xyz = cl[["x", "y", "z"]].to_numpy(float)
    order = np.lexsort((s, t))
    t, s, xyz = t[order], s[order], xyz[order]
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    rel = []
    for a, b in zip(starts, np.r_[starts[1:], len(t)]):
        if b - a < 3 or s[b - 1] < grid[-1]:
            continue
        rel.append(np.column_stack([np.interp(grid, s[a:b], xyz[a:b, k]) - xyz[a, k] for k in range(3)]))
    if len(rel) < 3:
        return np.nan
    r = np.asarray(rel)
    return float(np.sqrt(((r - r.mean(axis=0)) ** 2).sum(axis=2).mean()))


def _head_wiggle(t: np.ndarray, xy: np.ndarray) -> float:
    dt = np.median(np.diff(t))
    w = max(3, int(round(0.1 / dt)) | 1)
    if len(xy) <= w:
        return np.nan
    trend = uniform_filter1d(xy, size=w, axis=0, mode="nearest")
    h = w // 2
    res = (xy - trend)[h:len(xy) - h]
    return float(np.sqrt((res ** 2).sum(axis=1).mean()))


def _head_spin_deg(rows: pd.DataFrame) -> float:
    """RMS angle (deg) of the spinning body axis about its mean direction (NaN without orientation).

    A swimming cell's head rolls and precesses, so xi1 sweeps a cone or a great circle; an immotile
    head keeps its axes (up to measurement noise of a few degrees).
    """
    from ..orientation import track_axes

    axes = track_axes(rows)
    if not axes:
        return np.nan
    v = axes.get("e1", axes["e3"])
    v = v[np.isfinite(v).all(axis=1)]
    if len(v) < 3:
        return np.nan
    mean = v.mean(axis=0)
    norm = np.linalg.norm(mean)
    if norm < 1e-9:  # the axis sweeps a whole great circle
        return 90.0
    cos = np.clip(v @ (mean / norm), -1.0, 1.0)
    return float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))


def motility_state(tracks: Tracks) -> pd.DataFrame:
    """Per-track motility class (module docstring).

    Returns
    -------
    pandas.DataFrame
        ``track_id, motility, beat_um`` (flagellar shape RMS, or head wiggle RMS without a
        centreline; um), ``beat_source`` ("centreline" / "head"), ``drift_um_s`` (net x-y speed),
        ``axial_um_s`` (net z speed), ``reason``.
    """
    rows = []
    ok_units = tracks.length_unit == "um" and tracks.time_unit == "s"
    cl = tracks.centreline
    cl_by = dict(tuple(cl.groupby("track_id", sort=False))) if cl is not None and len(cl) else {}
    data = tracks.data
    t_all = data["t"].to_numpy(float)
    p_all = Tracks.positions(data)
    for tid, idx in data.groupby("track_id", sort=False).indices.items():
        rec: dict[str, Any] = {"track_id": str(tid), "motility": "unknown", "beat_um": np.nan, "beat_source": None,
               "drift_um_s": np.nan, "axial_um_s": np.nan, "reason": ""}
        p, t = p_all[idx], t_all[idx]
        ok = np.isfinite(p).all(axis=1)
        p, t = p[ok], t[ok]
        if not ok_units:
            rec["reason"] = f"units {tracks.length_unit}/{tracks.time_unit}, not um/s"
        elif len(t) < 5 or t[-1] - t[0] < MIN_DURATION_S:
            rec["reason"] = f"shorter than {MIN_DURATION_S:g} s"
        else:
            T = t[-1] - t[0]
            n_end = max(1, min(len(t) // 4, int(round(0.05 / np.median(np.diff(t))))))
            net = p[-n_end:].mean(axis=0) - p[:n_end].mean(axis=0)
            rec["drift_um_s"] = float(np.linalg.norm(net[:2]) / T)
            rec["axial_um_s"] = float(abs(net[2]) / T)
            if str(tid) in cl_by:
                rec["beat_um"], rec["beat_source"], floor = _shape_rms(cl_by[str(tid)]), "centreline", BEAT_MIN_UM
            else:
                rec["beat_um"], rec["beat_source"], floor = _head_wiggle(t, p[:, :2]), "head", HEAD_WIGGLE_MIN_UM
            if not np.isfinite(rec["beat_um"]):
                rec["reason"] = "beat amplitude not measurable"
            elif rec["beat_um"] >= floor:
                rec["motility"] = "motile"
                rec["reason"] = f"beats ({rec['beat_source']} RMS {rec['beat_um']:.2f} um)"
            elif rec["beat_source"] == "head" and (spin := _head_spin_deg(data.iloc[idx])) >= HEAD_SPIN_MIN_DEG:
                rec["motility"] = "motile"
                rec["reason"] = (f"head spins (axis RMS {spin:.0f} deg about its mean) although its lateral wiggle "
                                 f"(RMS {rec['beat_um']:.2f} um) is below {floor:g} um")
            else:
                state = "immotile" if rec["drift_um_s"] < DRIFT_MAX_UM_S else "drifting"
                rec["motility"] = state
                rec["reason"] = (f"no beat ({rec['beat_source']} RMS {rec['beat_um']:.2f} um < {floor:g}); "
                                 f"x-y drift {rec['drift_um_s']:.1f} um/s, along z {rec['axial_um_s']:.1f} um/s")
        rows.append(rec)
    return pd.DataFrame(rows, columns=["track_id", "motility", "beat_um", "beat_source", "drift_um_s", "axial_um_s",
                                       "reason"])
