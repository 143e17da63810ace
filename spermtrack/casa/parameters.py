"""CASA parameters of one path (SPEC s7): the same code on 3D positions and on 2D projections.

``casa_parameters(positions, fps, window_s, mode)`` returns VCL, VSL, VAP, LIN, STR, WOB,
ALH_mean, ALH_max and BCF for an ``(n, 2)`` or ``(n, 3)`` array of uniformly sampled positions.

Definitions (N samples, T = (N - 1) / fps):

* VCL = sum |p(i+1) - p(i)| / T; VSL = |p(N) - p(1)| / T;
  VAP = length of the average path / its duration; LIN = VSL/VCL, WOB = VAP/VCL (fractions,
  not percent); STR = straightness of the average path: its end-to-end distance / its length
  (= VSL/VAP with both taken on the average path over the same span of time), at most 1 by the
  triangle inequality. The raw-endpoint VSL divided by VAP mixes two time spans and the beat
  phase of the raw end points, and exceeded 1 on short or noisy tracks. ``mode="opencasa"``
  keeps openCASA's STR = VSL/VAP (raw end points), which can exceed 1.
* ``mode="default"``: the average path is a *centred* moving average spanning ``w`` frames,
  ``w = round(window_s * fps)`` (see :func:`~spermtrack.casa.geometry.centred_average`).
  The lateral displacement of each raw sample is its offset from the average path at the same
  instant, minus the component along the average path. ALH = 2 x the lateral distance at its
  local maxima (mean: ``ALH_mean``, largest: ``ALH_max``). BCF = sign changes of the lateral
  displacement per second, i.e. *crossings per second* (a sinusoidal wiggle of frequency f
  gives 2 f): in 2D the sign is the side of the average path (left/right of its tangent), which
  is exactly a crossing of the raw path over the average path; in 3D, where segments never
  intersect, it is the sign along one fixed transverse direction, the principal axis of the
  lateral displacements over the track (the main wiggle direction; any transverse direction
  gives the same count for a helix). The fixed direction assumes an average path that does not
  turn by more than ~90 degrees over the track.
* ``mode="opencasa"``: openCASA's choices (Alquezar-Baeta et al. 2019, ``Kinematics.java``,
  ``SignalProcessing.java``): trailing moving average of ``w`` frames (default 4; N - w + 1
  points); VAP = VCL of the averaged track; for each average-path segment j the "riser" is the
  smallest positive distance from its midpoint, along its normal, to the raw segments
  j .. j + w - 2; ALH = 2 x mean and 2 x max of the risers that are strict local maxima of
  their neighbours (0 when there is none, as openCASA); BCF = number of raw segments that
  intersect (or touch) any average-path segment x fps / (number of average points - 1).
  Differences from openCASA, on purpose: positions are averaged in floating point (openCASA
  casts positions and their mean to ``int``, a defect that shifts the average path by up to a
  pixel); the riser distance is computed with vectors, so the axis-parallel cases that
  openCASA's slope form returns as 0 are measured (a horizontal raw segment over a horizontal
  average segment, or vertical over vertical); two zero-length segments (a still frame against
  a repeated average point, frequent after openCASA's truncation) do not count as meeting,
  whereas ``java.awt.geom.Line2D`` says they always do. As in openCASA, a noise-free straight path
  lies *on* its average path, so collinear segments count as intersections and BCF is then
  large: that is openCASA's result, reproduced. For 3D positions (not an openCASA case) the
  riser uses the normal *plane* at the midpoint and BCF the 3D sign-change rule above,
  relative to the trailing average aligned with the centre of its window.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from .geometry import (
    STILL_TOLERANCE,
    centred_average,
    lateral_displacement,
    local_maxima,
    midpoint_normal_distance,
    path_length,
    principal_direction,
    segments_intersect,
    sign_changes,
    trailing_average,
)

Mode = Literal["default", "opencasa"]

#: CASA parameters, in output order.
PARAMETERS = ["VCL", "VSL", "VAP", "LIN", "STR", "WOB", "ALH_mean", "ALH_max", "BCF"]

#: openCASA's default averaging window, frames.
OPENCASA_WINDOW_FRAMES = 4

#: Default window when the beat frequency is unknown, seconds (SPEC s7).
DEFAULT_WINDOW_S = 1.0 / 6.0

def window_frames(window_s: float | None, fps: float, mode: Mode = "default") -> int:
    """Averaging window in frames: ``round(window_s * fps)``.

    ``window_s=None`` gives 1/6 s in the default mode and 4 frames in the openCASA mode.
    """
    if window_s is None:
        if mode == "opencasa":
            return OPENCASA_WINDOW_FRAMES
        window_s = DEFAULT_WINDOW_S
    if not (np.isfinite(window_s) and window_s > 0):
        raise ValueError(f"window_s must be a positive number of seconds, got {window_s!r}")
    w = int(round(window_s * fps))
    lowest = 2 if mode == "opencasa" else 1
    if w < lowest:
        raise ValueError(f"window_s={window_s:g} at fps={fps:g} is {window_s * fps:.3g} frames; "
                         f"the {mode} mode needs at least {lowest}")
    return w


def _ratio(a: float, b: float) -> float:
    return a / b if (np.isfinite(a) and np.isfinite(b) and b > 0) else math.nan


def _check(positions, fps: float) -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"positions must have shape (n, 2) or (n, 3), got {p.shape}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    bad = np.nonzero(~np.all(np.isfinite(p), axis=1))[0]
    if len(bad):
        raise ValueError(f"non-finite positions at samples {bad[:10].tolist()}{' ...' if len(bad) > 10 else ''}")
    if len(p) < 3:
        raise ValueError(f"too short: {len(p)} samples (CASA needs at least 3)")
    return p


def _side_signal(lateral: np.ndarray, tangent: np.ndarray, scale: float) -> np.ndarray:
    """Signed lateral displacement whose sign changes are crossings (see module notes).

    Offsets below ``STILL_TOLERANCE * scale`` are rounding residue, set to 0 (no crossing).
    """
    if lateral.shape[1] == 2:
        side = tangent[:, 0] * lateral[:, 1] - tangent[:, 1] * lateral[:, 0]
    else:
        side = lateral @ principal_direction(lateral)
    return np.where(np.abs(side) > STILL_TOLERANCE * scale, side, 0.0)


def _lateral_bcf(raw: np.ndarray, average: np.ndarray, scale: float, fps: float):
    lateral, tangent = lateral_displacement(raw, average, scale)
    bcf = sign_changes(_side_signal(lateral, tangent, scale)) * fps / (len(average) - 1)
    return lateral, bcf


def _vap(average: np.ndarray, n: int, fps: float, w: int, out: dict, notes: list[str]) -> bool:
    """VAP = path length of the average path / its duration; False (with a note) when it is too short."""
    m = len(average)
    if m < 2:
        notes.append(f"track ({n} samples) is not longer than the averaging window ({w} frames): "
                     "VAP, STR, WOB, ALH and BCF not computed")
        return False
    out["VAP"] = path_length(average) * fps / (m - 1)
    out["_VSL_average"] = float(np.linalg.norm(average[-1] - average[0])) * fps / (m - 1)
    return True


def _default(p: np.ndarray, fps: float, w: int, out: dict, notes: list[str], scale: float) -> None:
    average, offset = centred_average(p, w)
    if not _vap(average, len(p), fps, w, out, notes):
        return
    m = len(average)
    raw = p[offset:offset + m]
    lateral, out["BCF"] = _lateral_bcf(raw, average, scale, fps)
    distance = np.linalg.norm(lateral, axis=1)
    peaks = local_maxima(distance)
    if len(peaks):
        out["ALH_mean"] = 2.0 * float(distance[peaks].mean())
        out["ALH_max"] = 2.0 * float(distance[peaks].max())
    else:
        notes.append("lateral distance has no local maximum (track shorter than one wiggle): ALH not computed")


def opencasa_risers(p: np.ndarray, average: np.ndarray, w: int) -> np.ndarray:
    """openCASA's riser per average-path segment (NaN where no raw segment is met)."""
    j = np.arange(len(average) - 1)[:, None]
    k = j + np.arange(w - 1)[None, :]  # raw segments of the window of average point j
    d = midpoint_normal_distance(p[k], p[k + 1], average[j], average[j + 1])
    d = np.where(d > 0, d, np.inf)
    r = d.min(axis=1)
    return np.where(np.isfinite(r), r, np.nan)


def _opencasa_bcf_2d(p: np.ndarray, average: np.ndarray, fps: float) -> float:
    """Raw segments that meet any average-path segment, x fps / (average points - 1).

    Only pairs whose midpoints are closer than the sum of their half-lengths can meet, so a k-d
    tree of average-segment midpoints gives the candidates (O(N log N) instead of N x M tests).
    """
    a0, a1 = average[:-1], average[1:]
    r0, r1 = p[:-1], p[1:]
    half_a = 0.5 * np.linalg.norm(a1 - a0, axis=1)
    half_r = 0.5 * np.linalg.norm(r1 - r0, axis=1)
    tree = cKDTree(0.5 * (a0 + a1))
    reach = half_r + half_a.max() + 1e-12 * (1.0 + np.abs(p).max())  # touching pairs included
    candidates = tree.query_ball_point(0.5 * (r0 + r1), reach)
    counts = np.fromiter((len(c) for c in candidates), dtype=int, count=len(candidates))
    if counts.sum() == 0:
        return 0.0
    i = np.repeat(np.arange(len(r0)), counts)
    j = np.concatenate([np.asarray(c, dtype=int) for c in candidates if len(c)])
    meets = segments_intersect(r0[i], r1[i], a0[j], a1[j])
    hits = np.unique(i[meets]).size
    return hits * fps / (len(average) - 1)


def _opencasa(p: np.ndarray, fps: float, w: int, out: dict, notes: list[str], scale: float) -> None:
    average = trailing_average(p, w)
    if not _vap(average, len(p), fps, w, out, notes):
        return
    m = len(average)
    r = opencasa_risers(p, average, w)
    r0, r1, r2 = r[:-2], r[1:-1], r[2:]
    peak = np.isfinite(r0) & np.isfinite(r1) & np.isfinite(r2) & (r1 > r0) & (r1 > r2)
    out["ALH_mean"] = 2.0 * float(r1[peak].mean()) if peak.any() else 0.0
    out["ALH_max"] = 2.0 * float(r1[peak].max()) if peak.any() else 0.0
    if p.shape[1] == 2:
        out["BCF"] = _opencasa_bcf_2d(p, average, fps)
    else:
        half = (w - 1) / 2  # raw sample (or midpoint of two) at the centre of each window
        lo, hi = int(math.floor(half)), int(math.ceil(half))
        centre = 0.5 * (p[lo:lo + m] + p[hi:hi + m])
        out["BCF"] = _lateral_bcf(centre, average, scale, fps)[1]


def casa_parameters(positions, fps: float, window_s: float | None = None, mode: Mode = "default") -> dict:
    """CASA parameters of one uniformly sampled path, in 2D or 3D.

    Parameters
    ----------
    positions : array-like, shape (n, 2) or (n, 3)
        Head positions, one row per frame, in any length unit (µm for lab data, flagellum
        lengths L for dimensionless simulations). 2D and 3D go through the same code.
    fps : float
        Sampling rate, frames per time unit (per second; per beat for dimensionless tracks).
    window_s : float, optional
        Averaging window in the same time unit (seconds). ``None``: 1/6 s (default mode) or
        4 frames (openCASA mode). It is rounded to ``w = round(window_s * fps)`` frames.
    mode : {"default", "opencasa"}
        Definitions to use (module docstring).

    Returns
    -------
    dict
        ``VCL, VSL, VAP`` (length/time), ``LIN, STR, WOB`` (fractions 0-1), ``ALH_mean,
        ALH_max`` (length), ``BCF`` (crossings per time unit), ``window_frames`` (int) and
        ``note`` ("" when everything was computed, else why some values are NaN).

    Raises
    ------
    ValueError
        Wrong shape, non-finite positions, fewer than 3 samples, bad ``fps``/``window_s``/``mode``.
    """
    if mode not in ("default", "opencasa"):
        raise ValueError(f"mode must be 'default' or 'opencasa', got {mode!r}")
    p = _check(positions, fps)
    w = window_frames(window_s, fps, mode)
    out = dict.fromkeys(PARAMETERS, math.nan)
    notes: list[str] = []
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    duration = (len(p) - 1) / fps
    out["VCL"] = float(steps.sum()) / duration
    out["VSL"] = float(np.linalg.norm(p[-1] - p[0])) / duration
    scale = float(steps.mean())
    (_opencasa if mode == "opencasa" else _default)(p, fps, w, out, notes, scale)
    for key in ("VSL", "VAP"):  # rounding residue (a helix seen down its axis) is no motion
        if out[key] < STILL_TOLERANCE * out["VCL"]:
            out[key] = 0.0
    out["LIN"] = _ratio(out["VSL"], out["VCL"])
    vsl_average = out.pop("_VSL_average", math.nan)
    if mode == "opencasa":
        out["STR"] = _ratio(out["VSL"], out["VAP"])
    else:  # min: rounding residue of a straight average path
        out["STR"] = min(_ratio(vsl_average, out["VAP"]), 1.0)
    out["WOB"] = _ratio(out["VAP"], out["VCL"])
    out["window_frames"] = w
    out["note"] = "; ".join(notes)
    return out
