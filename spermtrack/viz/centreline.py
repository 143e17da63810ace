"""Imported flagellum centrelines: arrays for the rerun recording, a lab-data movie, kymograph PNGs.

* :func:`centreline_arrays` -- per track, the centreline of every row as an ``(n_rows, P, 3)``
  array (missing points bridged along the arc; a row without any trace collapses onto the
  head point), which :func:`spermtrack.viz.log_tracks` draws in the lab, comoving and body frames;
* :func:`movie_from_tracks` -- an MP4 of one recorded track, lab frame and body frame side by side
  (:func:`spermtrack.viz.write_swimmer_movie`);
* :func:`kymograph_pngs` -- body-frame curvature, out-of-plane angle and torsion against arclength
  and time, one PNG per track (:func:`spermtrack.beat.kymographs` gives the numbers).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..tracks import Tracks


def _track_centreline(tracks: Tracks, track_id: str, rows: pd.DataFrame) -> np.ndarray:
    from ..beat.frame import centreline_array

    assert tracks.centreline is not None
    t, arc, c = centreline_array(tracks.centreline, track_id)
    out = np.full((len(rows), len(arc), 3), np.nan)
    pos = Tracks.positions(rows)
    lookup = {round(float(v), 9): i for i, v in enumerate(t)}
    idx = np.arange(len(arc))
    for r, tr in enumerate(rows["t"].to_numpy(float)):
        i = lookup.get(round(tr, 9))
        if i is not None and np.isfinite(c[i]).all(axis=1).sum() >= 2:
            frame = c[i]
            ok = np.isfinite(frame).all(axis=1)
            out[r] = np.column_stack([np.interp(idx, idx[ok], frame[ok, k]) for k in range(3)])
        else:
            out[r] = pos[r]
    return out


def centreline_arrays(tracks: Tracks) -> dict[str, np.ndarray]:
    """Per track id, the centreline at each row of the track table, ``(n_rows, P, 3)`` (length unit of the table).

    Tracks without centreline points are left out; an empty dict when there is no centreline.
    """
    if tracks.centreline is None or tracks.centreline.empty:
        return {}
    have = set(tracks.centreline["track_id"].astype(str))
    return {tid: _track_centreline(tracks, tid, rows) for tid, rows in tracks if tid in have}


def movie_from_tracks(tracks: Tracks, path: str | Path, track_id: str | None = None, *, every: int = 1,
                      fps: float = 25.0, **kwargs) -> dict:
    """MP4 of one recorded track with its centreline: lab frame (left) and body frame (right).

    Only rows with a position, an orientation (e3 and e1) and a trace are drawn; ``every``-th row.
    Returns :func:`spermtrack.viz.write_swimmer_movie`'s dict.
    """
    from ..orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, orientation_kind, track_rotations
    from .movie import write_swimmer_movie

    arrays = centreline_arrays(tracks)
    if not arrays:
        raise ValueError("these tracks have no flagellum centreline: nothing to draw")
    tid = str(track_id) if track_id is not None else next(iter(arrays))
    if tid not in arrays:
        raise ValueError(f"track {tid} has no centreline (tracks with one: {', '.join(arrays)})")
    rows = tracks.track(tid)
    ocols = [c for c in (*QUAT_COLUMNS, *E3_COLUMNS, *E1_COLUMNS) if c in rows.columns]
    if orientation_kind(rows) not in ("quaternion", "directors"):
        raise ValueError(f"track {tid} has no full orientation (quaternions or e3 and e1)")
    good = np.isfinite(Tracks.positions(rows)).all(axis=1) & np.isfinite(rows[ocols].to_numpy(float)).all(axis=1)
    good &= np.isfinite(arrays[tid]).all(axis=(1, 2))
    sel = np.flatnonzero(good)[:: max(1, int(every))]
    if len(sel) == 0:
        raise ValueError(f"track {tid}: no row has a position, an orientation and a trace")
    rot = track_rotations(rows.iloc[sel])
    assert rot is not None
    kwargs.setdefault("title", tid)
    kwargs.setdefault("time_unit", tracks.time_unit)
    return write_swimmer_movie(path, arrays[tid][sel], Tracks.positions(rows)[sel], rot,
                               rows["t"].to_numpy(float)[sel], fps=fps, **kwargs)


def file_part(name: str) -> str:
    """``name`` safe as a file name: runs of characters other than ``[A-Za-z0-9._-]`` become ``_``."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "track"


def kymograph_pngs(kymographs: pd.DataFrame, folder: str | Path, *, dpi: int = 120, prefix: str = "") -> list[Path]:
    """One PNG per track (``<folder>/<prefix><track_id>_kymograph.png``) from :func:`spermtrack.beat.kymographs`.

    ``prefix`` (e.g. the source file's name and ``_``) keeps the PNGs of several inputs apart;
    characters other than ``[A-Za-z0-9._-]`` in the name become ``_``.

    Panels: in-plane curvature [1/um] (signed, towards +xi1 positive), out-of-plane angle [deg],
    torsion [1/um] (colour range clipped at the 2nd and 98th percentiles: torsion is noisy where
    the curvature is small); x = arclength from the head [um], y = time [s].
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for tid, df in kymographs.groupby("track_id", sort=False):
        t = np.unique(df["t"].to_numpy(float))
        s = np.unique(df["s"].to_numpy(float))
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True, constrained_layout=True)
        panels = [("curvature_per_um", "in-plane curvature [1/um]", "RdBu_r", 1.0, True),
                  ("out_of_plane_angle_rad", "out-of-plane angle [deg]", "PuOr_r", 180 / np.pi, True),
                  ("torsion_per_um", "torsion [1/um]", "PiYG", 1.0, True)]
        for ax, (col, label, cmap, scale, symmetric) in zip(axes, panels):
            img = df.pivot_table(index="t", columns="s", values=col, aggfunc="first").reindex(index=t, columns=s)
            z = img.to_numpy(float) * scale
            finite = z[np.isfinite(z)]
            v = float(np.percentile(np.abs(finite), 98)) if finite.size else 1.0
            m = ax.imshow(z, aspect="auto", origin="lower", cmap=cmap, vmin=-v if symmetric else None, vmax=v,
                          extent=[s[0], s[-1], t[0], t[-1]], interpolation="nearest")
            ax.set_xlabel("arclength from the head [um]")
            ax.set_title(label)
            fig.colorbar(m, ax=ax, shrink=0.85)
        axes[0].set_ylabel("time [s]")
        fig.suptitle(f"{tid}: body-frame kymographs")
        out = folder / f"{file_part(prefix + str(tid))}_kymograph.png"
        fig.savefig(out, dpi=dpi)
        plt.close(fig)
        written.append(out)
    return written
