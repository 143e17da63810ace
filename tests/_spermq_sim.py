"""Simulated swimmers written as SpermQ-MF exports (tests of conditioning and of the beat analysis).

``swimmer_centreline`` simulates one cell with ``sim`` (the xyz-model: ``alpha > 0`` rolls,
planar ``B > 0`` circles), samples it at ``fps`` and makes it dimensional (flagellum length in
um, beat frequency in Hz); ``swimmer_export`` writes it with
:func:`spermtrack.io.synthetic_spermq.write_synthetic_spermq`.

``model="kappa"`` (with ``kappa0``, ``tau``) simulates the kappa-model instead (``alpha`` and ``B``
unused). Presets (``CELLS``): ``"human"`` rolls (45 um, 20 Hz, alpha 0.3: about 190 deg of roll per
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
def _simulation(k: float, B: float, alpha: float, model: str = "xyz", kappa0: float = 0.0, tau: float = 0.0):
    if model == "kappa":
        return sim.simulate(sim.KappaWaveform(kappa0=kappa0, tau=tau, k=k), n_phases=16)
    return sim.simulate(sim.XYZWaveform(k=k, B=B, alpha=alpha), n_phases=16)


def swimmer_centreline(cell: str = "human", duration_s: float = 1.0, fps: float = 500.0, n_points: int = 83,
                       R0: Rotation | None = None, x0=(50.0, 40.0, 10.0), track_id: str | None = None,
                       **override) -> SwimmerTruth:
    """Dimensional centreline and head track of a simulated swimmer (positions um, t s).

    The centreline starts at the head centre (arc 0, SpermQ-MF's first trace point), runs along
    the head axis to the junction (``a3`` of the head, 2 um for 45 um) and then along the flagellum.
    """
    p = {**CELLS[cell], **override}
    s = _simulation(p["k"], p["B"], p["alpha"], p.get("model", "xyz"), p.get("kappa0", 0.0), p.get("tau", 0.0))
    L, f = p["length_um"], p["beat_hz"]
    R0 = R0 if R0 is not None else Rotation.from_euler("zyx", [20, 70, 10], degrees=True)
    x0 = np.asarray(x0, float)
    tid = track_id or cell
    head, meta = s.track_table(fps=fps, duration_s=duration_s, length_um=L, beat_hz=f, track_id=tid, R0=R0, x0=x0)
    t = head["t"].to_numpy()
    # as SpermQ-MF, the trace starts at the head centre: straight along xi3 to the junction, then
    # the flagellum (arclength s - a3)
    phase = 2 * np.pi * f * t
    a3 = float(s.head.junction[2])
    sfl = np.linspace(0.0, 1.0, n_points)
    inside = np.arange(0.0, a3 - 1e-9, 1.0 / (n_points - 1))
    x, R = s.trajectory(phase)
    c = np.empty((len(t), len(inside) + n_points, 3))
    for i, ph in enumerate(phase):
        body = np.asarray(s.waveform.centreline(sfl, ph % (2 * np.pi)), float) + np.array([0.0, 0.0, a3])
        body = np.vstack([np.column_stack([np.zeros_like(inside), np.zeros_like(inside), inside]), body])
        c[i] = x[i] + R[i].apply(body)
    c = x0 + L * R0.apply(c.reshape(-1, 3)).reshape(c.shape)
    arc = L * np.concatenate([inside, a3 + sfl])
    n_points = len(arc)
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
