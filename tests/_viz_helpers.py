"""Synthetic tracks for the viz tests: a head spinning like a top about a known axis."""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.orientation import rotation_columns

#: tilt of xi3 from the precession axis (deg), spin rate (Hz), helix radius (um), advance (um/s)
TILT_DEG, SPIN_HZ, RADIUS, ADVANCE = 35.0, 2.0, 4.0, 30.0
HEAD = (1.6, 1.0, 2.0)  # head semi-axes, um


def spinning_top(n: int = 400, fps: float = 100.0, track_id: str = "cell1", axis=(0.0, 0.0, 1.0),
                 x0=(0.0, 0.0, 0.0)) -> tuple[pd.DataFrame, Rotation, np.ndarray]:
    """Helical head path about ``axis`` with the body frame precessing about it at a fixed tilt.

    R(t) = A Rz(w t) Rx(tilt), where A turns z onto ``axis``: xi3 keeps the angle ``TILT_DEG``
    to ``axis`` exactly; xi1 stays perpendicular to it (psi1 = 90), xi2 at psi2 = 90 - tilt.
    Returns (rows, rotations, unit axis).
    """
    t = np.arange(n) / fps
    w = 2 * np.pi * SPIN_HZ
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    A = Rotation.align_vectors([axis], [[0.0, 0.0, 1.0]])[0]
    rot = A * Rotation.from_rotvec(np.outer(w * t, [0, 0, 1])) * Rotation.from_euler("x", TILT_DEG, degrees=True)
    local = np.column_stack([RADIUS * np.cos(w * t), RADIUS * np.sin(w * t), ADVANCE * t])
    pos = np.asarray(x0, float) + A.apply(local)
    df = pd.concat([pd.DataFrame({"track_id": track_id, "t": t, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}),
                    rotation_columns(rot)], axis=1)
    return df, rot, axis


def two_tracks(n: int = 400, fps: float = 100.0) -> tuple[Tracks, dict]:
    """``cell1`` precessing about z, ``cell 2/b`` (a name that needs escaping) about (1, 1, 1)."""
    a, rot_a, n_a = spinning_top(n, fps, "cell1")
    b, rot_b, n_b = spinning_top(n // 2, fps, "cell 2/b", axis=(1.0, 1.0, 1.0), x0=(10.0, -5.0, 3.0))
    tracks = Tracks(pd.concat([a, b], ignore_index=True), {"fps": fps})
    return tracks, {"cell1": (rot_a, n_a), "cell 2/b": (rot_b, n_b)}


def observables_for(axes: dict) -> pd.DataFrame:
    """An observables-shaped table with the true axes and tilt angles."""
    return pd.DataFrame([{"track_id": tid, "status": "ok", "nx": n[0], "ny": n[1], "nz": n[2],
                          "psi1_deg": 90.0, "psi2_deg": 90.0 - TILT_DEG, "psi3_deg": TILT_DEG}
                         for tid, (_, n) in axes.items()])


def analytic_speed() -> float:
    """|dx/dt| of the helix: sqrt((r w)^2 + v^2), um/s."""
    return float(np.hypot(RADIUS * 2 * np.pi * SPIN_HZ, ADVANCE))
