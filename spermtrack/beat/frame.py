"""The cell's body frame per frame, from a flagellum centreline.

Input is a centreline ``c`` of shape ``(F, P, 3)`` (frames x arc positions x xyz, um, NaN =
missing point) sampled at arc positions ``arc`` (P,) um, arc 0 = the head centre (SpermQ-MF's
first trace point). Per frame:

* head: the arc-0 point;
* xi3: the least-squares slope dc/ds over a proximal arc window (default 2.5-10 um). The first
  microns are skipped: in a multifocal reconstruction they have the worst z precision. xi3
  points from the head towards the flagellum. A frame whose points span less than two thirds of
  the window (e.g. its proximal points are missing) has no xi3;
* xi1: the beat plane of that frame alone, so it follows the plane however fast the cell rolls.
  The lateral displacement w (perpendicular to xi3, relative to the head point, as a complex
  number in a reference basis of that plane) of the points in the beat-plane window (default
  2.5-45 um) is fitted by a travelling wave with a linear envelope,
  ``w = zeta (a0 + ap exp(i k zeta) + am exp(-i k zeta) + a1 zeta)`` (zeta = axial distance from
  the junction; a1 takes up a static bend), linear least squares per frame; a wave ``A [cos(k zeta - t) xi1 - alpha sin(k zeta - t) xi2]``
  has ``arg ap + arg am = 2 angle(xi1)``, so xi1 is found from a single frame even for a
  three-dimensional beat (a principal-axis fit of a partial wavelength is not: it turns with the
  wave). The wavenumber k is the one that best explains all frames. The sign of xi1 is continuous
  from frame to frame (against an amplitude-weighted memory of the last frames) and the whole track is flipped so that the
  flagellum bends towards +xi1 on average (mean curvature >= 0, the side of the static
  curvature; a convention: a beat without static curvature has no preferred side);
* out_of_plane: (|am| - |ap|) / (|am| + |ap|) turned into the ratio alpha of the minor to the major
  amplitude of the wave (0 = planar; near 1 the beat plane is undefined).

The estimated frame moves with the beat relative to the rigid head (xi3 is the proximal slope,
which bends with the flagellum), but it is a function of the body-frame shape only, so it is
beat-periodic for a steady swimmer; :mod:`spermtrack.beat.roll` uses that.
"""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

#: Default arc window [um] of the xi3 fit and of the beat-plane (xi1) estimate.
AXIS_WINDOW_UM = (2.5, 10.0)
PLANE_WINDOW_UM = (2.5, 45.0)
#: Fraction of the xi3 window that the points of a frame must span.
AXIS_COVERAGE = 2.0 / 3.0


def centreline_array(centreline: pd.DataFrame, track_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One track's long-form centreline (``track_id, t, s, x, y, z``) -> ``(t (F,), arc (P,), c (F, P, 3))``.

    Frames are the distinct ``t`` of the track, arc positions the distinct ``s`` (rounded to
    1e-6 um); absent points are NaN.
    """
    cl = centreline[centreline["track_id"].astype(str) == str(track_id)]
    if cl.empty:
        raise ValueError(f"track {track_id}: no centreline points")
    t, ti = np.unique(cl["t"].to_numpy(float), return_inverse=True)
    arc, si = np.unique(np.round(cl["s"].to_numpy(float), 6), return_inverse=True)
    c = np.full((len(t), len(arc), 3), np.nan)
    c[ti, si] = cl[["x", "y", "z"]].to_numpy(float)
    return t, arc, c


def axis_slope(s: np.ndarray, c: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Least-squares slope dc/ds per frame over the points ``use`` (F, P) bool; ``c`` (F, P, 3).

    Returns (F, 3); NaN where fewer than 3 points are used.
    """
    w = use.astype(float)
    sw = w.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        sbar = (w * s).sum(axis=1, keepdims=True) / sw
        cz = np.where(use[..., None], c, 0.0)
        cbar = (w[..., None] * cz).sum(axis=1, keepdims=True) / sw[..., None]
        ds = (s - sbar) * w
        num = (ds[..., None] * (cz - cbar)).sum(axis=1)
        den = (ds * (s - sbar)).sum(axis=1, keepdims=True)
        out = num / den
    out[use.sum(axis=1) < 3] = np.nan
    return out


def _plane_basis(e3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A reference basis (u, v) of the plane perpendicular to each e3, continuous in time."""
    mean = np.nanmean(e3, axis=0) if np.isfinite(e3).any() else np.array([0.0, 0.0, 1.0])
    ref = np.eye(3)[int(np.argmin(np.abs(mean)))]
    u = ref - np.einsum("fk,k->f", e3, ref)[:, None] * e3
    with np.errstate(invalid="ignore", divide="ignore"):
        u = u / np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(e3, u)


def wave_coefficients(w: np.ndarray, zeta: np.ndarray, use: np.ndarray, k: float, static_bend: bool = True
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame least squares of the complex lateral displacement ``w`` (F, P) on a travelling wave.

    Model ``w = zeta * (a0 + ap exp(i k zeta) + am exp(-i k zeta) + a1 zeta / 100)`` over the
    points ``use`` (a1: a static bend, scaled by 100 um to keep the system well conditioned; left
    out when ``static_bend`` is False); returns the coefficients (F, 3 or 4) complex (a0, ap, am[, a1])
    and the residual sum of squares (F,).
    """
    z = np.where(use, zeta, 0.0)
    cols = [np.ones_like(z), np.exp(1j * k * z), np.exp(-1j * k * z)] + ([z / 100.0] if static_bend else [])
    X = z[..., None] * np.stack(cols, axis=-1)
    X = np.where(use[..., None], X, 0.0)
    wu = np.where(use, w, 0.0)
    XtX = np.einsum("fpi,fpj->fij", X.conj(), X) + 1e-9 * np.eye(len(cols))
    Xtw = np.einsum("fpi,fp->fi", X.conj(), wu)
    a = np.linalg.solve(XtX, Xtw[..., None])[..., 0]
    resid = wu - np.einsum("fpi,fi->fp", X, a)
    return a, (np.abs(resid) ** 2).sum(axis=1)


def axis_tangent(s: np.ndarray, c: np.ndarray, use: np.ndarray, at: float) -> np.ndarray:
    """Tangent dc/ds at arc ``at`` of a per-frame least-squares parabola through the points ``use``.

    ``s`` (1, P) or (F, P), ``c`` (F, P, 3), ``use`` (F, P) bool; (F, 3), NaN with fewer than 4 points.
    """
    u = np.where(use, np.broadcast_to(s, use.shape) - at, 0.0)
    X = np.stack([np.ones_like(u), u, u * u], axis=-1) * use[..., None]
    XtX = np.einsum("fpi,fpj->fij", X, X) + 1e-12 * np.eye(3)
    Xtc = np.einsum("fpi,fpk->fik", X, np.where(use[..., None], c, 0.0))
    out = np.linalg.solve(XtX, Xtc)[:, 1, :]
    out[use.sum(axis=1) < 4] = np.nan
    return out


def body_frames(arc: np.ndarray, c: np.ndarray, *, axis_window_um: tuple[float, float] = AXIS_WINDOW_UM,
                plane_window_um: tuple[float, float] = PLANE_WINDOW_UM, junction_um: float = 2.0,
                wavenumber_per_um: float | None = None, static_bend: bool = True,
                axis_fit: str = "slope") -> dict[str, Any]:
    """Head point, xi3, xi1 and the beat's out-of-plane ratio per frame (see the module docstring).

    Parameters
    ----------
    arc : (P,) arc positions [um], arc 0 = head centre.
    c : (F, P, 3) centreline [um], NaN = missing.
    axis_window_um : (lo, hi) arc window of the xi3 fit [um].
    plane_window_um : (lo, hi) arc window of the beat-plane estimate [um].
    junction_um : distance of the head-flagellum junction from the head centre along xi3 [um]
        (the origin of the amplitude envelope).
    wavenumber_per_um : wavenumber of the travelling wave [rad/um]; None = the value that best
        explains all frames (scanned from 0.3 to 3 wavelengths over the seen arc).

    Returns
    -------
    dict with ``head`` (F, 3) um, ``e3`` (F, 3), ``e1`` (F, 3) unit vectors, ``out_of_plane``
    (F,) ratio of the minor to the major amplitude of the wave (0 = planar), ``phase`` (F,) wave
    phase [rad], ``amplitude`` (F,) slope of the major amplitude per um of zeta, ``offset`` (F,)
    static lateral slope along xi1 per um of zeta, ``rss`` (F,) residual sum of squares [um^2]
    and ``n_points`` (F,) of the wave fit, ``axis_points`` (F,), ``wavenumber_per_um`` (float);
    NaN rows where undetermined.
    """
    lo3, hi3 = axis_window_um
    lo1, hi1 = plane_window_um
    if not (0 <= lo3 < hi3) or not (0 <= lo1 < hi1):
        raise ValueError(f"arc windows must be 0 <= lo < hi, got xi3 {axis_window_um}, xi1 {plane_window_um}")
    s = np.asarray(arc, float) - float(arc[0])
    valid = np.isfinite(c).all(axis=2)
    head = np.where(valid[:, :1], c[:, 0, :], np.nan)
    in3 = valid & ((s >= lo3 - 1e-9) & (s <= hi3 + 1e-9))[None, :]
    # the points must cover most of the window: an axis fitted on one end of it only (e.g. the
    # proximal points missing) is a different, biased axis -- that frame has none (NaN)
    s_in = np.where(in3, s[None, :], np.nan)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        span = np.nanmax(s_in, axis=1) - np.nanmin(s_in, axis=1)
    in3 &= (np.nan_to_num(span) >= AXIS_COVERAGE * (min(hi3, float(s.max())) - lo3))[:, None]
    if axis_fit == "slope":
        e3 = axis_slope(s[None, :], c, in3)
    elif axis_fit == "tangent":
        e3 = axis_tangent(s[None, :], c, in3, junction_um)
    else:
        raise ValueError(f"axis_fit must be 'slope' or 'tangent', got {axis_fit!r}")
    with np.errstate(invalid="ignore"):
        e3 = e3 / np.linalg.norm(e3, axis=1, keepdims=True)
    rel = c - head[:, None, :]
    along = np.einsum("fpk,fk->fp", rel, e3)
    lat = rel - along[..., None] * e3[:, None, :]
    u, v = _plane_basis(e3)
    w = np.einsum("fpk,fk->fp", lat, u) + 1j * np.einsum("fpk,fk->fp", lat, v)
    zeta = along - junction_um
    use = valid & ((s >= lo1 - 1e-9) & (s <= hi1 + 1e-9))[None, :] & (zeta > 0)
    ok = np.isfinite(e3).all(axis=1) & np.isfinite(head).all(axis=1) & (use.sum(axis=1) >= 6)
    use &= ok[:, None]
    w = np.where(use, w, 0.0)
    zeta = np.where(use, zeta, 0.0)
    if wavenumber_per_um is None:
        span = max(float(np.nanmax(np.where(use, zeta, np.nan))) if use.any() else 1.0, 1.0)
        grid = 2 * np.pi / span * np.linspace(0.3, 3.0, 55)
        sub = slice(None, None, max(1, len(w) // 100))  # 100 frames are plenty to place k
        rss = np.array([wave_coefficients(w[sub], zeta[sub], use[sub], k, static_bend)[1].sum() for k in grid])
        i = int(np.argmin(rss))
        k = float(grid[i])
        if 0 < i < len(grid) - 1:
            a_, b_, c_ = rss[i - 1: i + 2]
            den = a_ - 2 * b_ + c_
            if den > 0:
                k += 0.5 * (a_ - c_) / den * float(grid[1] - grid[0])
    else:
        k = float(wavenumber_per_um)
    a, rss_frames = wave_coefficients(w, zeta, use, k, static_bend)
    ap, am = np.abs(a[:, 1]), np.abs(a[:, 2])
    beta = 0.5 * (np.angle(a[:, 1]) + np.angle(a[:, 2]))      # orientation of the major axis, mod pi
    phase = 0.5 * (np.angle(a[:, 2]) - np.angle(a[:, 1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        oop = np.abs(am - ap) / (am + ap)
    e1 = np.cos(beta)[:, None] * u + np.sin(beta)[:, None] * v
    ok &= (am + ap) > 1e-9
    e1[~ok] = np.nan
    oop[~ok] = np.nan
    phase[~ok] = np.nan
    good = np.flatnonzero(ok)
    if len(good):
        # sign continuity against a short amplitude-weighted memory of the previous frames, so that
        # one frame with a poorly defined plane (a weak or noisy wave) cannot flip the track
        weight = (ap + am) ** 2
        ref = np.zeros(3)
        for i in good.tolist():
            if e1[i] @ ref < 0:
                e1[i] = -e1[i]
            ref = 0.5 * ref + weight[i] * e1[i]
        # side convention: the flagellum bends towards +xi1 on average (mean curvature >= 0)
        y = np.einsum("fpk,fk->fp", np.where(use[..., None], lat, np.nan)[good], e1[good])
        with np.errstate(invalid="ignore"):
            bend = np.nanmean(y[:, 2:] - 2 * y[:, 1:-1] + y[:, :-2]) if y.shape[1] > 2 else 0.0
        if np.isfinite(bend) and bend < 0:
            e1 = -e1
    amplitude = np.where(ok, ap + am, np.nan)
    with np.errstate(invalid="ignore"):
        side = np.sign(np.einsum("fk,fk->f", e1, np.cos(beta)[:, None] * u + np.sin(beta)[:, None] * v))
        offset = np.real(a[:, 0] * np.exp(-1j * beta)) * side
    offset[~ok] = np.nan
    # xi1 -> -xi1 is beta -> beta + pi, which shifts the wave phase by pi: phase mod 2 pi
    phase = np.angle(np.exp(1j * (phase + np.where(side < 0, np.pi, 0.0))))
    return {"head": head, "e3": e3, "e1": e1, "out_of_plane": oop, "phase": phase, "amplitude": amplitude,
            "offset": offset, "rss": rss_frames, "n_points": use.sum(axis=1), "axis_points": in3.sum(axis=1),
            "wavenumber_per_um": k}


def body_coordinates(c: np.ndarray, head: np.ndarray, e3: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """Centreline in the body frame: (F, P, 3) with components (xi1, xi2, xi3) [um], origin the head point."""
    e2 = np.cross(e3, e1)
    basis = np.stack([e1, e2, e3], axis=1)  # (F, 3 body axes, 3 lab)
    return np.einsum("fij,fpj->fpi", basis, c - head[:, None, :])
