"""Analytic tracks for the CASA tests (positions in µm, time in s)."""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.special import ellipe

from spermtrack import Tracks


def times(fps: float, duration: float) -> np.ndarray:
    return np.arange(int(round(duration * fps)) + 1) / fps


def sinusoid(fps=500.0, f=10.0, v=50.0, amplitude=3.0, duration=1.0, phase=0.3) -> np.ndarray:
    """Planar wiggle y = A sin(2 pi f t + phase) on a straight line x = v t: (n, 2)."""
    t = times(fps, duration)
    return np.column_stack([v * t, amplitude * np.sin(2 * np.pi * f * t + phase)])


def sinusoid_arc_speed(f, v, amplitude) -> float:
    """Mean arc-length speed of :func:`sinusoid`: (2/pi) sqrt(v^2 + (A w)^2) E(m)."""
    aw = amplitude * 2 * np.pi * f
    m = aw**2 / (v**2 + aw**2)
    return 2 / np.pi * np.sqrt(v**2 + aw**2) * ellipe(m)


def helix(fps=500.0, f=10.0, v=50.0, radius=5.0, duration=1.0, phase=0.0) -> np.ndarray:
    """Helix of radius r about the z axis, advancing v along z, f turns per second: (n, 3)."""
    t = times(fps, duration)
    a = 2 * np.pi * f * t + phase
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), v * t])


def as_tracks(paths: dict, fps: float, meta: dict | None = None, t0: float = 0.0) -> Tracks:
    frames = []
    for tid, p in paths.items():
        p = np.asarray(p, float)
        cols = {"x": p[:, 0], "y": p[:, 1]}
        if p.shape[1] == 3:
            cols["z"] = p[:, 2]
        frames.append(pd.DataFrame({"track_id": tid, "t": t0 + np.arange(len(p)) / fps, **cols}))
    return Tracks(pd.concat(frames, ignore_index=True), {"fps": fps, **(meta or {})})
