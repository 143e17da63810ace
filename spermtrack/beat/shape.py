"""Body-frame shape of the flagellum: tangent angle, curvature, torsion, out-of-plane angle.

Derivatives along the arc are Savitzky-Golay derivatives (quartic, over ``smooth_um`` of arc, default 8 um) of
the body-frame coordinates (xi1, xi2, xi3); interior missing points are bridged linearly for
the filter, points beyond the last seen one stay missing.

* tangent angle theta(s) = atan2(xi1', xi3') [rad]: the angle of the flagellum in the beat
  plane (xi1-xi3) from the head axis;
* in-plane curvature d(theta)/ds [1/um], signed (positive bends towards +xi1);
* 3D curvature |r' x r''| / |r'|^3 and torsion (r' x r'') . r''' / |r' x r''|^2 [1/um];
* out-of-plane angle asin(xi2' / |r'|) [rad].
"""
from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

#: Default arc length [um] of the Savitzky-Golay derivative filter: 0.1 um localisation noise
#: gives ~0.01 1/um of curvature noise, and a 45 um wavelength is passed almost unchanged.
SMOOTH_UM = 8.0


def _fill_along_arc(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bridge missing points within each frame; returns (filled, mask of points inside the seen range)."""
    F, P, _ = b.shape
    ok = np.isfinite(b).all(axis=2)
    filled = np.full_like(b, np.nan)
    inside = np.zeros((F, P), bool)
    idx = np.arange(P)
    for f in range(F):
        g = np.flatnonzero(ok[f])
        if len(g) < 2:
            continue
        inside[f, g[0]: g[-1] + 1] = True
        for k in range(3):
            filled[f, :, k] = np.interp(idx, g, b[f, g, k])
    return filled, inside


def arc_derivatives(body: np.ndarray, arc: np.ndarray, smooth_um: float = SMOOTH_UM) -> tuple[np.ndarray, ...]:
    """First, second and third arc derivatives (F, P, 3) of the body-frame centreline ``body``.

    ``arc`` (P,) uniformly spaced [um]; ``smooth_um`` the filter length [um] (at least 5 points).
    """
    ds = float(np.median(np.diff(arc)))
    win = max(5, int(round(smooth_um / ds)) | 1)
    win = min(win, len(arc) if len(arc) % 2 else len(arc) - 1)
    filled, inside = _fill_along_arc(body)
    good = np.isfinite(filled).all(axis=(1, 2))
    out = []
    for d in (1, 2, 3):
        r = np.full_like(body, np.nan)
        if good.any() and win >= 5:
            r[good] = savgol_filter(filled[good], win, min(4, win - 1), deriv=d, delta=ds, axis=1, mode="interp")
        r[~inside] = np.nan
        out.append(r)
    return tuple(out)


def shape_signals(body: np.ndarray, arc: np.ndarray, smooth_um: float = SMOOTH_UM) -> dict[str, np.ndarray]:
    """Body-frame shape per frame and arc position (each (F, P); see the module docstring).

    Returns ``tangent_angle`` [rad], ``curvature`` (in-plane, signed) [1/um], ``curvature_3d`` and
    ``torsion`` [1/um], ``out_of_plane_angle`` [rad].
    """
    d1, d2, d3 = arc_derivatives(body, arc, smooth_um)
    x1, x2, x3 = d1[..., 0], d1[..., 1], d1[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        theta = np.arctan2(x1, x3)
        kappa = (x3 * d2[..., 0] - x1 * d2[..., 2]) / (x1 ** 2 + x3 ** 2)
        cr = np.cross(d1, d2)
        speed = np.linalg.norm(d1, axis=2)
        k3 = np.linalg.norm(cr, axis=2) / speed ** 3
        tors = np.einsum("fpk,fpk->fp", cr, d3) / np.einsum("fpk,fpk->fp", cr, cr)
        oop = np.arcsin(np.clip(x2 / speed, -1, 1))
    return {"tangent_angle": theta, "curvature": kappa, "curvature_3d": k3, "torsion": tors,
            "out_of_plane_angle": oop}
