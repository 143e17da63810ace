"""CASA parameters of many tracks at once: tracks of equal length stacked into one array.

:func:`stacked_parameters` computes exactly what :func:`~spermtrack.casa.casa_parameters`
computes in its default mode (centred average path, lateral displacement, ALH at the local
maxima, BCF as sign changes), on a ``(k, n, d)`` array of ``k`` tracks of ``n`` samples each,
with numpy operations over the whole stack. A lab recording of 10⁵ short tracks then costs a
few array operations per distinct track length instead of a few hundred Python calls per
track. Results equal the one-track function to rounding (the tests compare them).

The openCASA mode (k-d tree of segment midpoints, one per track) is not stacked; the driver
computes it track by track.
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import STILL_TOLERANCE
from .parameters import PARAMETERS

#: Most samples (tracks x frames) stacked in one array: the work arrays (3 MB each for 64
#: tracks x 2,000 frames) stay in the CPU cache; stacks of 4,096 such tracks (200 MB arrays)
#: were 17 % slower. Short tracks stack by thousands.
STACK_SAMPLES = 131_072


def stack_size(n_samples: int) -> int:
    """Tracks of ``n_samples`` each stacked in one array (at least one)."""
    return max(1, STACK_SAMPLES // max(int(n_samples), 1))


def _norms(v: np.ndarray) -> np.ndarray:
    """Euclidean norms along the last axis (``einsum``: several times faster than ``np.linalg.norm`` for d = 2, 3)."""
    return np.sqrt(np.einsum("...d,...d->...", v, v))


def sign_changes_stacked(values: np.ndarray) -> np.ndarray:
    """Sign changes along the last axis of ``(k, m)`` values, exact zeros skipped (as :func:`sign_changes`)."""
    s = np.sign(values)
    m = s.shape[-1]
    idx = np.where(s != 0, np.arange(m), -1)
    last = np.maximum.accumulate(idx, axis=-1)  # index of the latest non-zero sign up to i
    prev = np.concatenate([np.full(s.shape[:-1] + (1,), -1), last[..., :-1]], axis=-1)
    prev_sign = np.take_along_axis(s, np.maximum(prev, 0), axis=-1)
    return np.count_nonzero((s != 0) & (prev >= 0) & (s != prev_sign), axis=-1)


def principal_directions(vectors: np.ndarray) -> np.ndarray:
    """First right singular vector of each ``(m, d)`` block of ``(k, m, d)`` finite vectors; 0 where all are 0."""
    out = np.zeros((vectors.shape[0], vectors.shape[2]))
    moving = np.any(vectors != 0, axis=(1, 2))
    if moving.any():
        out[moving] = np.linalg.svd(vectors[moving], full_matrices=False)[2][:, 0]
    return out


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ok = np.isfinite(a) & np.isfinite(b) & (b > 0)
    return np.where(ok, a / np.where(ok, b, 1.0), math.nan)


def stacked_parameters(positions: np.ndarray, fps: float, w: int) -> tuple[dict[str, np.ndarray], list[str]]:
    """Default-mode CASA parameters of ``k`` tracks of ``n`` finite, uniformly sampled positions.

    Parameters
    ----------
    positions : numpy.ndarray, shape (k, n, d)
        ``d = 2`` or ``3``, ``n >= 3``, any length unit, all finite.
    fps : float
        Frames per time unit.
    w : int
        Averaging window in frames (:func:`~spermtrack.casa.window_frames`).

    Returns
    -------
    values : dict of numpy.ndarray
        :data:`~spermtrack.casa.PARAMETERS` -> ``(k,)`` values (units as
        :func:`~spermtrack.casa.casa_parameters`).
    notes : list of str
        Per track, ``""`` or why some values are NaN.
    """
    P = np.asarray(positions, float)
    k, n, d = P.shape
    if n < 3:
        raise ValueError(f"too short: {n} samples (CASA needs at least 3)")
    out = {p: np.full(k, math.nan) for p in PARAMETERS}
    notes = [""] * k
    steps = _norms(np.diff(P, axis=1))
    duration = (n - 1) / fps
    out["VCL"] = steps.sum(axis=1) / duration
    out["VSL"] = np.linalg.norm(P[:, -1] - P[:, 0], axis=1) / duration
    scale = steps.mean(axis=1)
    c = np.cumsum(np.concatenate([np.zeros((k, 1, d)), P], axis=1), axis=1)
    box = (c[:, w:] - c[:, :-w]) / w
    average, offset = (box, (w - 1) // 2) if w % 2 else (0.5 * (box[:, :-1] + box[:, 1:]), w // 2)
    m = average.shape[1]
    vsl_average = np.full(k, math.nan)
    if m < 2:
        notes = [f"track ({n} samples) is not longer than the averaging window ({w} frames): "
                 "VAP, STR, WOB, ALH and BCF not computed"] * k
    else:
        out["VAP"] = _norms(np.diff(average, axis=1)).sum(axis=1) * fps / (m - 1)
        # STR on the average path alone (end-to-end / length: at most 1), as casa_parameters does
        vsl_average = np.linalg.norm(average[:, -1] - average[:, 0], axis=1) * fps / (m - 1)
        raw = P[:, offset:offset + m]
        g = np.gradient(average, axis=1)
        gnorm = _norms(g)[..., None]
        moving = gnorm[..., 0] > STILL_TOLERANCE * np.maximum(scale, np.finfo(float).tiny)[:, None]
        tangent = np.where(moving[..., None], g / np.where(gnorm > 0, gnorm, 1.0), 0.0)
        delta = raw - average
        lateral = delta - np.einsum("kmd,kmd->km", delta, tangent)[..., None] * tangent
        if d == 2:
            side = tangent[..., 0] * lateral[..., 1] - tangent[..., 1] * lateral[..., 0]
        else:
            side = np.einsum("kmd,kd->km", lateral, principal_directions(lateral))
        side = np.where(np.abs(side) > STILL_TOLERANCE * scale[:, None], side, 0.0)
        out["BCF"] = sign_changes_stacked(side) * fps / (m - 1)
        distance = _norms(lateral)
        if m >= 3:
            mid = distance[:, 1:-1]
            peak = (mid >= distance[:, :-2]) & (mid >= distance[:, 2:]) & np.isfinite(mid)
        else:
            mid = peak = np.zeros((k, 0), dtype=bool)
        count = peak.sum(axis=1)
        has = count > 0
        out["ALH_mean"] = np.where(has, 2.0 * np.where(peak, mid, 0.0).sum(axis=1) / np.maximum(count, 1), math.nan)
        out["ALH_max"] = np.where(has, 2.0 * np.where(peak, mid, -np.inf).max(axis=1, initial=-np.inf), math.nan)
        for i in np.flatnonzero(~has):
            notes[i] = "lateral distance has no local maximum (track shorter than one wiggle): ALH not computed"
    for key in ("VSL", "VAP"):  # rounding residue (a helix seen down its axis) is no motion
        out[key] = np.where(out[key] < STILL_TOLERANCE * out["VCL"], 0.0, out[key])
    out["LIN"] = _ratio(out["VSL"], out["VCL"])
    out["STR"] = np.minimum(_ratio(vsl_average, out["VAP"]), 1.0)  # min: rounding residue of a straight path
    out["WOB"] = _ratio(out["VAP"], out["VCL"])
    return out, notes
