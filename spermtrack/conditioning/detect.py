"""Frames to reject: jump frames (robust step statistics) and late trace starts (centreline).

Both tests use only distances between positions, so a rigid rotation or translation of the
data changes none of their decisions.
"""
from __future__ import annotations

import numpy as np

#: Floor of the robust step scale, as a fraction of the median step (noise-free tracks have a MAD ~ 0).
SCALE_FLOOR = 0.05


def step_scale(steps: np.ndarray) -> tuple[float, float]:
    """Median and robust standard deviation (1.4826 MAD, floored) of per-frame steps."""
    med = float(np.median(steps))
    mad = float(np.median(np.abs(steps - med)))
    scale = max(1.4826 * mad, SCALE_FLOOR * med, 1e-12)
    return med, scale


def jump_frames(frames: np.ndarray, positions: np.ndarray, threshold: float,
                max_run: int) -> tuple[np.ndarray, np.ndarray]:
    """Jump samples and persistent shifts of one track.

    Parameters
    ----------
    frames : ndarray (n,) int
        Frame numbers of the samples (increasing; gaps allowed).
    positions : ndarray (n, 3)
        Finite positions (any length unit).
    threshold : float
        Robust z above which a step is large (see :class:`ConditioningSettings`).
    max_run : int
        Longest excursion (frames) that may return to the path.

    Returns
    -------
    jumps : ndarray (n,) bool
        Samples off the path (an excursion that returns, or an outlying first/last sample).
    shifts : ndarray (n,) bool
        Samples that start a persistent displacement (a large step with no return): the track is
        split before them.
    """
    n = len(positions)
    jumps = np.zeros(n, bool)
    shifts = np.zeros(n, bool)
    if n < 5 or not np.isfinite(threshold):
        return jumps, shifts
    gaps = np.diff(frames).astype(float)
    d = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    med, scale = step_scale(d / gaps)

    def large(dist: np.ndarray | float, g: np.ndarray | float) -> np.ndarray:
        return (np.asarray(dist) - np.asarray(g) * med) / (scale * np.sqrt(g)) > threshold

    big = large(d, gaps)
    i = 0
    while i < n - 1:
        if not big[i]:
            i += 1
            continue
        if i == 0 and not big[1]:       # the first sample is the outlier
            jumps[0] = True
            i = 1
            continue
        ref = i
        back = None
        for j in range(i + 2, n):
            g = frames[j] - frames[ref]
            if frames[j] - frames[i + 1] >= max_run:
                break
            if not large(float(np.linalg.norm(positions[j] - positions[ref])), g):
                back = j
                break
        if back is not None:
            jumps[i + 1:back] = True
            i = back
        elif i == n - 2:                # the last sample is the outlier
            jumps[n - 1] = True
            i = n
        else:
            shifts[i + 1] = True
            i += 1
    return jumps, shifts


def _late_pass(order: np.ndarray, head: np.ndarray, traces: list, tolerance_um: float, skip: np.ndarray,
               late: np.ndarray, start: np.ndarray) -> None:
    ref = None
    for i in order:
        tr = traces[i]
        if tr is None or not np.isfinite(head[i]).all():
            continue
        if ref is not None:
            s_ref, c_ref = ref
            dist = np.linalg.norm(c_ref - head[i], axis=1)
            k = int(np.argmin(dist))
            if not np.isfinite(start[i]) or s_ref[k] > start[i]:
                start[i] = s_ref[k]
            if s_ref[k] > tolerance_um and dist[k] <= tolerance_um:
                late[i] = True
                continue
        if not skip[i]:
            ref = tr


def late_trace_starts(head: np.ndarray, traces: list[tuple[np.ndarray, np.ndarray] | None],
                      tolerance_um: float, skip: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Frames whose flagellum trace starts down the flagellum of a neighbouring accepted frame.

    A frame is a late start when its first trace point lies on the trace of the previous (or,
    in a second pass, the next) accepted frame -- within ``tolerance_um`` of it -- at an
    arclength beyond ``tolerance_um``: the trace begins mid-flagellum and its first point is not
    the head.

    Parameters
    ----------
    head : ndarray (n, 3)
        First trace point of every frame (NaN when missing), frames in time order.
    traces : list of (s (P,), xyz (P, 3)) or None
        The frame's trace (arclength from its first point, um; positions um).
    tolerance_um : float
    skip : ndarray (n,) bool, optional
        Frames already rejected: never used as the reference.

    Returns
    -------
    late : ndarray (n,) bool
    start_um : ndarray (n,)
        Largest arclength, over both passes, of the neighbouring trace point nearest to this
        frame's first point (NaN where there is no reference).
    """
    n = len(head)
    late = np.zeros(n, bool)
    start = np.full(n, np.nan)
    skip = np.zeros(n, bool) if skip is None else skip
    _late_pass(np.arange(n), head, traces, tolerance_um, skip, late, start)
    _late_pass(np.arange(n)[::-1], head, traces, tolerance_um, skip | late, late, start)
    return late, start
