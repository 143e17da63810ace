"""Gap filling on a uniform frame grid: positions by cubic spline, orientations on SO(3) / S^2.

Every function takes the frame numbers of the known samples and of the frames to fill; the
known frames must bracket the frames to fill (no extrapolation).
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation, Slerp

#: Butterworth order of the optional low-pass (run forwards and backwards: zero phase).
SMOOTH_ORDER = 4


def fill_positions(known: np.ndarray, values: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Cubic-spline (not-a-knot) values at ``missing`` frames from ``values`` (n, d) at ``known``.

    With fewer than 4 known frames the interpolation is linear.
    """
    if len(missing) == 0:
        return np.empty((0, values.shape[1]))
    if len(known) < 4:
        return np.column_stack([np.interp(missing, known, values[:, j]) for j in range(values.shape[1])])
    return CubicSpline(known, values, axis=0)(missing)


def fill_rotations(known: np.ndarray, rotations: Rotation, missing: np.ndarray) -> Rotation:
    """Spherical linear interpolation (``scipy.spatial.transform.Slerp``) between known orientations."""
    return Slerp(known.astype(float), rotations)(missing.astype(float))


def fill_axes(known: np.ndarray, axes: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Unit vectors at ``missing`` frames, along the great circle between the bracketing known ones.

    The rotation taking one known axis to the next (about their common normal) is scaled by
    the fraction of the gap (``Rotation.from_rotvec``): the axis moves at constant angular speed
    on the sphere, the e3-only analogue of Slerp.
    """
    out = np.empty((len(missing), 3))
    if len(missing) == 0:
        return out
    idx = np.searchsorted(known, missing)
    a, b = axes[idx - 1], axes[idx]
    frac = (missing - known[idx - 1]) / (known[idx] - known[idx - 1])
    cross = np.cross(a, b)
    sin = np.linalg.norm(cross, axis=1)
    cos = np.einsum("ij,ij->i", a, b)
    angle = np.arctan2(sin, cos)
    with np.errstate(invalid="ignore", divide="ignore"):
        normal = np.where(sin[:, None] > 1e-12, cross / sin[:, None], 0.0)
    out = Rotation.from_rotvec(normal * (frac * angle)[:, None]).apply(a)
    return out


def lowpass(values: np.ndarray, cutoff: float, rate: float) -> np.ndarray | None:
    """Zero-phase Butterworth low-pass of ``values`` (n, d) along time; None if too short to filter.

    ``cutoff`` and ``rate`` in the same unit (Hz and frames per s).
    """
    if not 0 < cutoff < rate / 2:
        raise ValueError(f"smoothing cutoff {cutoff:g} must be below the Nyquist frequency {rate / 2:g}")
    sos = butter(SMOOTH_ORDER, cutoff, fs=rate, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    if len(values) <= padlen:
        return None
    return sosfiltfilt(sos, values, axis=0)
