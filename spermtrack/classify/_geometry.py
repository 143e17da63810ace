"""Beat-scale geometry of one track: beat time, screw fit, co-rotating frame, running mean.

Local helpers of the path-mode features. The central axis here is the axis of the best
rigid motion that maps the path onto itself shifted by one beat (the one-beat screw of the simulator's kinematics:
``x(t + 1 beat) = G x(t)`` holds exactly for simulated tracks and approximately for lab
tracks). Unlike a straight line fitted to the average path, it also exists for circular
(CR) and tightly wound helical (HR) paths.

Units: positions in the track's length unit, time in beats (``tau``), angles in radians
unless a name ends in ``_deg``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ..observables import path as obs_path

#: Highest harmonic of the beat kept by the anti-noise low-pass (lab frequency, in beats^-1).
LOWPASS_HARMONIC = 6.0


#: Rotations below this (rad per beat; 6e-5 deg) are round-off, never a resolved turn.
MIN_ROTATION = 1e-6


@dataclass(frozen=True)
class Screw:
    """Rigid motion per beat as a screw: rotation ``angle`` about ``axis`` through ``point``
    and advance ``advance`` along ``axis`` (``advance >= 0``: axis along the swimming direction).

    ``angle`` (rad per beat) is signed about ``axis``, ``|angle| <= pi``. When the rotation is
    below what the data resolve, ``axis`` is the translation direction (``snapped``);
    ``rotation`` (rad per beat, >= 0) is always that of the fitted rotation.
    """

    axis: np.ndarray
    point: np.ndarray
    angle: float
    advance: float
    residual: float  # RMS misfit of the superposition (length)
    rotation: float = 0.0
    significance: float = np.inf  # rotation / its standard error
    snapped: bool = False

    def basis(self) -> np.ndarray:
        """Orthonormal ``(3, 3)`` matrix with rows ``(e_u, e_v, axis)`` (right-handed)."""
        n = self.axis
        helper = np.eye(3)[np.argmin(np.abs(n))]
        e_u = np.cross(n, helper)
        e_u /= np.linalg.norm(e_u)
        return np.vstack([e_u, np.cross(n, e_u), n])


def lowpass_resample(tau: np.ndarray, p: np.ndarray, samples_per_beat: int) -> tuple[np.ndarray, np.ndarray]:
    """Low-pass the path at ``LOWPASS_HARMONIC`` beat harmonics and resample it uniformly.

    Parameters
    ----------
    tau : (n,) array, beats, strictly increasing.
    p : (n, 3) array, positions.
    samples_per_beat : int
        Output sampling (per beat).

    Returns
    -------
    tau_u, p_u : uniformly sampled beat times and positions (a natural cubic spline through
    the filtered samples). Gaussian filtering (sigma chosen so the -3 dB point is at
    ``LOWPASS_HARMONIC`` beat harmonics) makes the noise content nearly independent of the
    input frame rate; it is a no-op at coarse sampling. The filter's end effects (three sigma
    at each end) are cut off.
    """
    dt = np.median(np.diff(tau))
    sigma = 0.1325 / (LOWPASS_HARMONIC * dt)  # Gaussian -3 dB at f: sigma_t = 0.1325 / f
    if sigma > 0.3:
        p = gaussian_filter1d(p, sigma, axis=0, mode="nearest")
        trim = int(np.ceil(3 * sigma))  # the filter's end effects are not part of the path
        tau, p = tau[trim:len(tau) - trim], p[trim:len(p) - trim]
    spline = CubicSpline(tau, p, axis=0, bc_type="natural")
    n = int(np.floor((tau[-1] - tau[0]) * samples_per_beat)) + 1
    tau_u = tau[0] + np.arange(n) / samples_per_beat
    return tau_u, spline(tau_u)


def running_mean(p: np.ndarray, samples_per_beat: int) -> tuple[np.ndarray, slice]:
    """Centred running mean over exactly one beat (trapezoid rule on uniform samples).

    Returns the averaged positions for the samples that have a full beat around them and the
    slice of input samples they belong to. A one-beat window removes every beat harmonic.
    """
    s = samples_per_beat
    w = np.full(s + 1, 1.0 / s)
    w[0] = w[-1] = 0.5 / s
    avg = np.stack([np.convolve(p[:, k], w, mode="valid") for k in range(p.shape[1])], axis=1)
    half = s // 2
    return avg, slice(half, half + len(avg))


def column_sums(x: np.ndarray) -> np.ndarray:
    """Sums over the rows of an ``(n, k)`` array.

    ``einsum`` runs along the rows in one pass; ``x.sum(axis=0)`` with few columns is several
    times slower (0.02 against 0.08 ms for 4,800 x 3).
    """
    return np.einsum("ij->j", x)


def covariance(x: np.ndarray) -> np.ndarray:
    """Sample covariance ``(k, k)`` of the rows of an ``(n, k)`` array (as ``np.cov(x.T)``, n - 1 normalised)."""
    xc = x - column_sums(x) / len(x)
    return xc.T @ xc / (len(x) - 1)


def fit_rigid(x: np.ndarray, y: np.ndarray) -> tuple[Rotation, np.ndarray, float, np.ndarray]:
    """Best rigid motion ``y ~ R x + d`` (least squares; the observables' Kabsch fit).

    Returns the rotation, ``d``, the RMS misfit and the column sums of ``x`` (for its mean).
    """
    sx = column_sums(x)
    R, d = obs_path.kabsch(np.float64(len(x)), sx, column_sums(y), x.T @ y)
    misfit = x @ R.T + (d - y)
    resid = float(np.sqrt(np.einsum("ij,ij->", misfit, misfit) / len(x)))
    return Rotation.from_matrix(R, assume_valid=True), d, resid, sx  # Kabsch: a rotation to round-off


def screw_from_motion(rot: Rotation, d: np.ndarray, lag: float, centroid: np.ndarray,
                      residual: float = np.nan, rotation_se: float = 0.0) -> Screw:
    """Screw per beat of the rigid motion ``(rot, d)`` observed over ``lag`` beats.

    The decomposition is the observables' (:func:`spermtrack.observables.path.screw`); what
    counts as "no rotation" is decided here: a rotation below five standard errors
    (``rotation_se``, rad over the lag) or below ``MIN_ROTATION`` per beat (round-off) is not
    resolved, and the axis is then the translation direction (through ``centroid``), keeping
    the roll about it.
    """
    theta = float(rot.magnitude())
    if theta == 0 and np.linalg.norm(d) <= 1e-12:  # no motion at all
        return Screw(axis=np.array([0.0, 0.0, 1.0]), point=np.asarray(centroid, float).copy(), angle=0.0,
                     advance=0.0, residual=residual, rotation=0.0, significance=0.0, snapped=True)
    significance = theta / rotation_se if rotation_se > 0 else np.inf
    straight_rad = max(5 * rotation_se, MIN_ROTATION * lag) if np.linalg.norm(d) > 1e-12 else 0.0
    axis, angle, advance, point, snapped = obs_path.screw(rot.as_matrix(), np.asarray(d, float),
                                                          straight_deg=np.degrees(straight_rad),
                                                          rotvec=rot.as_rotvec())
    axis = np.asarray(axis, float)
    if snapped or not np.all(np.isfinite(point)):
        c = np.asarray(centroid, float).copy()
    else:
        c = point - (point - centroid) @ axis * axis  # the axis point next to the path
    return Screw(axis=axis, point=c, angle=float(angle) / lag, advance=float(advance) / lag, residual=residual,
                 rotation=theta / lag, significance=float(significance), snapped=bool(snapped))


def fit_screw(p: np.ndarray, samples_per_beat: int, n_independent: int | None = None,
              max_lag_beats: int = 8) -> Screw:
    """Screw per beat of a uniformly sampled path (``samples_per_beat`` samples per beat).

    First the rigid motion over one beat; then, when its rotation is small, over ``K`` beats
    (up to a quarter turn, at most ``max_lag_beats`` and half the track) for a better resolved
    roll. Angles above 180 degrees per beat alias (positions alone cannot tell them apart).
    The rotation's standard error is ``misfit / (lever sqrt(n_independent))``, with ``lever``
    the RMS distance of the path from the fitted rotation axis and ``n_independent`` the number
    of independent input samples; a rotation below five standard errors is not resolved.
    """
    s = samples_per_beat
    n_beats = (len(p) - 1) // s
    n_ind = n_independent if n_independent else len(p)
    centre = column_sums(p) / len(p)
    p = p - centre  # rotations about the path's centroid: well conditioned, translation invariant

    def one(k: int) -> Screw:
        x, y = p[:-k * s], p[k * s:]
        rot, d, res, sx = fit_rigid(x, y)
        rv = rot.as_rotvec()
        r = rv / np.linalg.norm(rv) if np.linalg.norm(rv) > 0 else np.array([0.0, 0.0, 1.0])
        # RMS distance from the axis r through the centroid: mean |xc|^2 - r.C.r (C: covariance of x)
        m = sx / len(x)
        cov = x.T @ x / len(x) - np.outer(m, m)
        lever = float(np.sqrt(max(np.trace(cov) - r @ cov @ r, 0.0)))
        n_eff = max(n_ind * (n_beats - k) / n_beats, 1.0)
        se = res / (lever * np.sqrt(n_eff)) if lever > 0 else np.inf
        return screw_from_motion(rot, d, float(k), np.zeros(3), res, rotation_se=se)

    screw = one(1)
    k = int(min(max_lag_beats, n_beats // 2, np.floor(np.pi / 2 / max(screw.rotation, 1e-6))))
    if k > 1:
        screw = one(k)
    return Screw(screw.axis, screw.point + centre, screw.angle, screw.advance, screw.residual,
                 screw.rotation, screw.significance, screw.snapped)


def axis_coordinates(p: np.ndarray, screw: Screw) -> np.ndarray:
    """Lab positions ``(n, 3)`` in the screw's axis coordinates ``(u, v, w)`` (:meth:`Screw.basis`, origin on the axis)."""
    return (p - screw.point) @ screw.basis().T


def corotating(p: np.ndarray, tau: np.ndarray, screw: Screw, x: np.ndarray | None = None) -> np.ndarray:
    """Positions in the frame that follows the screw: axis coordinates ``(u, v, w)``.

    ``q(tau) = B . R(-angle * tau) (p - c) - advance * tau * e_w`` with ``B`` the basis of
    :meth:`Screw.basis`; for an exactly screw-periodic track ``q`` is periodic in ``tau``.
    ``x``: :func:`axis_coordinates` of ``p``, when already computed.
    """
    # R(-angle tau) turns about the axis, the basis' third row: in axis coordinates it is the
    # plane rotation of (u, v) by -angle tau (no rotation object per sample)
    x = axis_coordinates(p, screw) if x is None else x
    turn = -screw.angle * (tau - tau[0])
    c, s = np.cos(turn), np.sin(turn)
    return np.column_stack([x[:, 0] * c - x[:, 1] * s, x[:, 0] * s + x[:, 1] * c,
                            x[:, 2] - screw.advance * (tau - tau[0])])
