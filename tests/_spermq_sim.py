"""Simulated swimmers written as SpermQ-MF exports (tests of conditioning and of the beat analysis).

``swimmer_centreline`` simulates one cell with ``sim`` (the xyz-model: ``alpha > 0`` rolls,
planar ``B > 0`` circles), samples it at ``fps`` and makes it dimensional (flagellum length in
um, beat frequency in Hz); ``swimmer_export`` writes it with
:func:`spermtrack.io.synthetic_spermq.write_synthetic_spermq`.

Presets (``CELLS``): ``"human"`` rolls (45 um, 20 Hz, alpha 0.3: about 190 deg of roll per
beat), ``"urchin"`` circles (45 um, 50 Hz, planar, B 0.3). The simulated truth (exact
observables in the table's units) is in ``SwimmerTruth.meta["simulation"]``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

import sim
from spermtrack import Tracks
from spermtrack.io.synthetic_spermq import ExportFaults, SyntheticExport, write_synthetic_spermq

CELLS = {
    "human": dict(k=2 * np.pi, B=0.0, alpha=0.3, length_um=45.0, beat_hz=20.0),
    "urchin": dict(k=2 * np.pi, B=0.3, alpha=0.0, length_um=45.0, beat_hz=50.0),
}


@dataclass
class SwimmerTruth:
    centreline: pd.DataFrame      # track_id, t, s, x, y, z (s, um)
    head: pd.DataFrame            # noise-free canonical head track (t s, um, quaternions)
    meta: dict                    # sidecar of the head track (simulation truth)


@lru_cache(maxsize=8)
def _simulation(k: float, B: float, alpha: float):
    return sim.simulate(sim.XYZWaveform(k=k, B=B, alpha=alpha), n_phases=16)


def swimmer_centreline(cell: str = "human", duration_s: float = 1.0, fps: float = 500.0, n_points: int = 83,
                       R0: Rotation | None = None, x0=(50.0, 40.0, 10.0), track_id: str | None = None,
                       **override) -> SwimmerTruth:
    """Dimensional centreline and head track of a simulated swimmer (positions um, t s)."""
    p = {**CELLS[cell], **override}
    s = _simulation(p["k"], p["B"], p["alpha"])
    L, f = p["length_um"], p["beat_hz"]
    R0 = R0 if R0 is not None else Rotation.from_euler("zyx", [20, 70, 10], degrees=True)
    x0 = np.asarray(x0, float)
    tid = track_id or cell
    head, meta = s.track_table(fps=fps, duration_s=duration_s, length_um=L, beat_hz=f, track_id=tid, R0=R0, x0=x0)
    t = head["t"].to_numpy()
    c = s.centreline(2 * np.pi * f * t, n_points)  # (F, P, 3) in L, from the identity start
    c = x0 + L * R0.apply(c.reshape(-1, 3)).reshape(c.shape)
    arc = np.linspace(0.0, L, n_points)
    cl = pd.DataFrame({"track_id": tid, "t": np.repeat(t, n_points), "s": np.tile(arc, len(t)),
                       "x": c[:, :, 0].ravel(), "y": c[:, :, 1].ravel(), "z": c[:, :, 2].ravel()})
    meta["species"] = "human" if cell == "human" else "sea_urchin"
    return SwimmerTruth(cl, head, meta)


def swimmer_export(folder: Path, cell: str = "human", faults: ExportFaults | None = None, seed: int = 0,
                   duration_s: float = 1.0, fps: float = 500.0, **override) -> tuple[SyntheticExport, SwimmerTruth]:
    """Simulate ``cell`` and write it as ``folder/<cell>_coordX/Y/Z.txt``."""
    truth = swimmer_centreline(cell, duration_s, fps, **override)
    export = write_synthetic_spermq(truth.centreline, Path(folder) / cell, faults=faults, seed=seed, fps=fps)
    return export, truth


def zscan_centreline(duration_s: float = 1.0, fps: float = 500.0, scan_um_s: float = 20.0, length_um: float = 45.0,
                     n_points: int = 83) -> pd.DataFrame:
    """An immotile cell (a fixed, slightly bent flagellum) seen while the stage scans along z."""
    t = np.arange(int(round(duration_s * fps)) + 1) / fps
    s = np.linspace(0.0, length_um, n_points)
    shape = np.column_stack([s * np.cos(0.3), 3.0 * np.sin(np.pi * s / length_um), s * np.sin(0.3)])
    shape = shape + np.array([30.0, 30.0, 5.0])
    c = shape[None, :, :] + np.outer(t, [0.0, 0.0, scan_um_s])[:, None, :]
    return pd.DataFrame({"track_id": "zscan", "t": np.repeat(t, n_points), "s": np.tile(s, len(t)),
                         "x": c[:, :, 0].ravel(), "y": c[:, :, 1].ravel(), "z": c[:, :, 2].ravel()})


def head_tracks(truth: SwimmerTruth) -> Tracks:
    return Tracks(truth.head.copy(), dict(truth.meta))
