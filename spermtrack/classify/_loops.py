"""Shape of a path projected on the plane normal to its axis: local loops and centre passes.

Inputs are uniformly resampled 2D paths (axis at the origin), ``s`` samples per beat.
"""
from __future__ import annotations

import numpy as np


def local_loops(xy: np.ndarray, max_gap: int, min_area: float, min_radius: float) -> np.ndarray:
    """Self-intersections that close a small loop away from the axis.

    A loop is found where segment ``i`` (``xy[i] -> xy[i+1]``) crosses segment ``j``
    (``2 <= j - i <= max_gap``). It counts when the closed sub-path
    (crossing point, ``xy[i+1] .. xy[j]``) encloses at least ``min_area`` (shoelace formula)
    and stays farther than ``min_radius`` from the axis (so the petals of a star, which pass
    through the middle, are not loops).

    Only segment pairs with overlapping bounding boxes get the exact crossing test (a cheap
    filter on slices; most pairs are far apart), which is what makes this fast.

    Returns
    -------
    (m, 2) int array of the ``(i, j)`` segment pairs of the loops found, ordered by
    ``j - i``, then ``i``.
    """
    n_seg = len(xy) - 1
    k_max = min(max_gap, n_seg - 1)
    if n_seg < 3 or k_max < 2:
        return np.empty((0, 2), int)
    a, b = xy[:-1], xy[1:]
    d = b - a
    i, j = _candidate_pairs(a, b, k_max)
    di, dj = d[i].T, d[j].T
    denom = di[0] * dj[1] - di[1] * dj[0]
    r = (a[j] - a[i]).T
    with np.errstate(divide="ignore", invalid="ignore"):
        s_i = (r[0] * dj[1] - r[1] * dj[0]) / denom
        s_j = (r[0] * di[1] - r[1] * di[0]) / denom
    hit = (np.abs(denom) > 1e-300) & (s_i >= 0) & (s_i < 1) & (s_j >= 0) & (s_j < 1)
    ii, jj, s_hit = i[hit], j[hit], s_i[hit]
    if len(ii) == 0:
        return np.empty((0, 2), int)
    px = a[ii] + s_hit[:, None] * d[ii]
    # polygon: crossing point P, vertices i+1 .. j, back to P; shoelace terms by prefix sums
    cross_terms = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    prefix = np.concatenate([[0.0], np.cumsum(cross_terms)])
    inner = prefix[jj] - prefix[ii + 1]  # terms for vertices i+1 .. j (edges i+1 -> j)
    close = (xy[jj, 0] * px[:, 1] - px[:, 0] * xy[jj, 1]) + (px[:, 0] * xy[ii + 1, 1] - xy[ii + 1, 0] * px[:, 1])
    area = 0.5 * np.abs(inner + close)
    rho = np.hypot(xy[:, 0], xy[:, 1])
    # min rho over the loop's vertices i+1 .. j (reduceat over the interleaved [i+1, j+1) ranges)
    run_min = np.minimum.reduceat(rho, np.column_stack([ii + 1, jj + 1]).ravel())[::2]
    keep = (area >= min_area) & (run_min > min_radius)
    return np.column_stack([ii[keep], jj[keep]])


def _candidate_pairs(a: np.ndarray, b: np.ndarray, k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Segment pairs ``(i, j = i + k)``, ``2 <= k <= k_max``, whose bounding boxes overlap (ordered by k, i).

    Two segments that cross both contain the crossing point, so their boxes overlap; the
    boxes get a round-off margin so that a crossing computed at a box edge is kept.
    """
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ends = np.abs(a[np.isfinite(a)])  # (NaN segments never cross; they must not spoil the margin)
    tol = 1e-9 * max(float(ends.max(initial=0.0)), 1e-300)
    (lx, ly), (hx, hy) = (lo - tol).T.copy(), (hi + tol).T.copy()
    n_seg = len(a)
    ii, jj = [], []
    for k in range(2, k_max + 1):
        m = n_seg - k
        i = np.flatnonzero((lx[k:] <= hx[:m]) & (lx[:m] <= hx[k:]) & (ly[k:] <= hy[:m]) & (ly[:m] <= hy[k:]))
        ii.append(i)
        jj.append(i + k)
    return np.concatenate(ii), np.concatenate(jj)


def centre_pass_fraction(xy: np.ndarray, samples_per_beat: int, radius: float) -> float:
    """Fraction of whole beats in which the projected path comes within ``radius`` of the axis."""
    s = samples_per_beat
    n_beats = (len(xy) - 1) // s
    if n_beats < 1:
        return np.nan
    rho = np.hypot(xy[: n_beats * s, 0], xy[: n_beats * s, 1]).reshape(n_beats, s)
    return float(np.mean(rho.min(axis=1) < radius))
