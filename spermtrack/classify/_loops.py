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

    Returns
    -------
    (m, 2) int array of the ``(i, j)`` segment pairs of the loops found.
    """
    n_seg = len(xy) - 1
    if n_seg < 3:
        return np.empty((0, 2), int)
    a, b = xy[:-1], xy[1:]
    d = b - a
    rho = np.hypot(xy[:, 0], xy[:, 1])
    # prefix sums of the shoelace terms x_m y_{m+1} - x_{m+1} y_m
    cross_terms = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    prefix = np.concatenate([[0.0], np.cumsum(cross_terms)])
    found = []
    run_min = np.minimum(rho[1:n_seg - 1], rho[2:n_seg])  # min rho over the loop vertices i+1 .. i+k, k = 2
    for k in range(2, min(max_gap, n_seg - 1) + 1):
        i = np.arange(n_seg - k)
        j = i + k
        if k > 2:
            run_min = np.minimum(run_min[:-1], rho[i + k])
        denom = d[i, 0] * d[j, 1] - d[i, 1] * d[j, 0]
        ok = np.abs(denom) > 1e-300
        r = a[j] - a[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            s_i = (r[:, 0] * d[j, 1] - r[:, 1] * d[j, 0]) / denom
            s_j = (r[:, 0] * d[i, 1] - r[:, 1] * d[i, 0]) / denom
        hit = ok & (s_i >= 0) & (s_i < 1) & (s_j >= 0) & (s_j < 1)
        if not hit.any():
            continue
        ii, jj = i[hit], j[hit]
        px = a[ii] + s_i[hit, None] * d[ii]
        # polygon: crossing point P, vertices i+1 .. j, back to P
        inner = prefix[jj] - prefix[ii + 1]  # terms for vertices i+1 .. j (edges i+1 -> j)
        close = (xy[jj, 0] * px[:, 1] - px[:, 0] * xy[jj, 1]) + (px[:, 0] * xy[ii + 1, 1] - xy[ii + 1, 0] * px[:, 1])
        area = 0.5 * np.abs(inner + close)
        far = run_min[hit] > min_radius
        keep = (area >= min_area) & far
        if keep.any():
            found.append(np.column_stack([ii[keep], jj[keep]]))
    return np.concatenate(found) if found else np.empty((0, 2), int)


def centre_pass_fraction(xy: np.ndarray, samples_per_beat: int, radius: float) -> float:
    """Fraction of whole beats in which the projected path comes within ``radius`` of the axis."""
    s = samples_per_beat
    n_beats = (len(xy) - 1) // s
    if n_beats < 1:
        return np.nan
    rho = np.hypot(xy[: n_beats * s, 0], xy[: n_beats * s, 1]).reshape(n_beats, s)
    return float(np.mean(rho.min(axis=1) < radius))
