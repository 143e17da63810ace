"""Path geometry used by CASA: projections, average paths, lateral displacement, segment tests.

Every function works on ``(n, d)`` position arrays with ``d = 2`` or ``3`` (any length
unit) and is vectorised over samples. Nothing here knows about time; the callers in
:mod:`spermtrack.casa.parameters` turn sample counts into seconds.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

#: Relative size below which a step of the average path counts as "not moving" (its tangent
#: is then undefined, e.g. a helix seen down its axis averages to a point).
STILL_TOLERANCE = 1e-9

_ON_SEGMENT = 1e-12

_NAMED_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def view_basis(view_axis: str | Sequence[float] = "z") -> np.ndarray:
    """Orthonormal in-plane basis ``(2, 3)`` of the image plane seen along ``view_axis``.

    Parameters
    ----------
    view_axis : {"x", "y", "z"} or array-like of 3 floats
        Viewing direction (the microscope's optical axis), lab frame. Need not be unit length.

    Returns
    -------
    numpy.ndarray, shape (2, 3)
        Rows ``e1, e2`` with ``e1 x e2 = n`` (unit viewing direction): ``e1`` is the lab x axis
        made perpendicular to ``n`` (the lab y axis when ``n`` is along x), ``e2 = n x e1``.
        Along z this is the microscope's (x, y); along x it is (y, z).
    """
    if isinstance(view_axis, str):
        key = view_axis.strip().lower()
        if key not in _NAMED_AXES:
            raise ValueError(f"view_axis must be 'x', 'y', 'z' or a 3-vector, got {view_axis!r}")
        n = np.array(_NAMED_AXES[key])
    else:
        n = np.asarray(view_axis, dtype=float).reshape(-1)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
            raise ValueError(f"view_axis must be a finite non-zero 3-vector, got {view_axis!r}")
        n = n / np.linalg.norm(n)
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ n) * n
    e1 /= np.linalg.norm(e1)
    return np.vstack([e1, np.cross(n, e1)])


def project(positions: np.ndarray, view_axis: str | Sequence[float] = "z") -> np.ndarray:
    """Orthographic projection of ``(n, 3)`` positions onto the image plane: ``(n, 2)``."""
    return np.asarray(positions, float) @ view_basis(view_axis).T


def boxcar_valid(positions: np.ndarray, w: int) -> np.ndarray:
    """Mean of every run of ``w`` consecutive samples: ``(n - w + 1, d)`` (cumulative sums)."""
    p = np.asarray(positions, float)
    c = np.cumsum(np.vstack([np.zeros((1, p.shape[1])), p]), axis=0)
    return (c[w:] - c[:-w]) / w


def centred_average(positions: np.ndarray, w: int) -> tuple[np.ndarray, int]:
    """Centred moving average spanning ``w`` frames, aligned with raw samples.

    Odd ``w``: the mean of ``w`` samples centred on sample ``j``. Even ``w``: the mean of the
    two boxcars of ``w`` samples either side of sample ``j`` (weights ½, 1, …, 1, ½ over
    ``w + 1`` samples). Both null the frequency ``fps / w`` and its harmonics exactly, so a
    window of one beat period removes a periodic wiggle sampled ``w`` times per beat.

    Returns
    -------
    average : numpy.ndarray, shape (m, d)
        ``m = n - w + 1`` (odd ``w``) or ``n - w`` (even ``w``).
    offset : int
        ``average[i]`` belongs to raw sample ``i + offset``.
    """
    box = boxcar_valid(positions, w)
    if w % 2:
        return box, (w - 1) // 2
    return 0.5 * (box[:-1] + box[1:]), w // 2


def trailing_average(positions: np.ndarray, w: int) -> np.ndarray:
    """openCASA's average path: point ``j`` is the mean of raw samples ``j .. j + w - 1``.

    ``n - w + 1`` points, in full floating point (openCASA truncates the positions to
    integers before averaging and the mean to an integer after: a defect not copied).
    """
    return boxcar_valid(positions, w)


def path_length(positions: np.ndarray) -> float:
    """Sum of the segment lengths of a polyline."""
    return float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())


def unit_tangents(path: np.ndarray, scale: float) -> np.ndarray:
    """Unit tangents of a polyline (central differences); zero where it does not move.

    ``scale`` is a typical step length of the raw path: steps of the average path shorter than
    ``STILL_TOLERANCE * scale`` have no direction.
    """
    if len(path) < 2:
        return np.zeros_like(path)
    g = np.gradient(path, axis=0)
    norm = np.linalg.norm(g, axis=1, keepdims=True)
    moving = norm[:, 0] > STILL_TOLERANCE * max(scale, np.finfo(float).tiny)
    return np.where(moving[:, None], g / np.where(norm > 0, norm, 1.0), 0.0)


def lateral_displacement(raw: np.ndarray, average: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Displacement of the raw path from the average path, transverse to the average path.

    Parameters
    ----------
    raw, average : numpy.ndarray, shape (m, d)
        Raw samples and the average path at the same instants.
    scale : float
        Typical raw step length (see :func:`unit_tangents`).

    Returns
    -------
    lateral : numpy.ndarray, shape (m, d)
        ``(raw - average)`` minus its component along the average path's tangent (the whole
        displacement where the average path does not move).
    tangent : numpy.ndarray, shape (m, d)
        Unit tangents of the average path (zero rows where it does not move).
    """
    tangent = unit_tangents(average, scale)
    d = raw - average
    return d - np.sum(d * tangent, axis=1, keepdims=True) * tangent, tangent


def local_maxima(values: np.ndarray) -> np.ndarray:
    """Interior samples not smaller than either neighbour (plateaus count at every sample).

    A constant signal (a helix seen along its axis: constant distance from the average path)
    is all maxima; a monotone one has none.
    """
    v = np.asarray(values, float)
    if len(v) < 3:
        return np.zeros(0, dtype=int)
    mid = v[1:-1]
    return np.nonzero((mid >= v[:-2]) & (mid >= v[2:]) & np.isfinite(mid))[0] + 1


def sign_changes(values: np.ndarray) -> int:
    """Number of sign changes of a sequence, exact zeros and NaN skipped (a touch is no crossing)."""
    s = np.sign(np.asarray(values, float))
    s = s[np.isfinite(s) & (s != 0)]
    return int(np.count_nonzero(s[1:] != s[:-1]))


def principal_direction(vectors: np.ndarray) -> np.ndarray:
    """Unit direction of largest spread of ``(m, d)`` vectors about zero (first right singular vector)."""
    ok = np.all(np.isfinite(vectors), axis=1)
    if not ok.any() or not np.any(vectors[ok]):
        return np.zeros(vectors.shape[1])
    return np.linalg.svd(vectors[ok], full_matrices=False)[2][0]


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def segments_intersect(a0, a1, b0, b1) -> np.ndarray:
    """Whether 2D segments ``a0-a1`` and ``b0-b1`` meet (touching and collinear overlap count).

    Broadcasts over leading dimensions. This is the test of ``java.awt.geom.Line2D.linesIntersect``
    (which openCASA's BCF uses) in double precision, except that two zero-length segments meet
    only if they coincide (Line2D says they always do).
    """
    o1 = _cross2(a1 - a0, b0 - a0)
    o2 = _cross2(a1 - a0, b1 - a0)
    o3 = _cross2(b1 - b0, a0 - b0)
    o4 = _cross2(b1 - b0, a1 - b0)
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    collinear = (o1 == 0) & (o2 == 0) & (o3 == 0) & (o4 == 0)
    overlap = np.all((np.maximum(a0, a1) >= np.minimum(b0, b1)) & (np.maximum(b0, b1) >= np.minimum(a0, a1)), axis=-1)
    return np.where(collinear, overlap, proper)


def midpoint_normal_distance(p0, p1, q0, q1) -> np.ndarray:
    """Distance from the midpoint of segment ``q0-q1`` to where its normal (line in 2D, plane in
    3D) meets segment ``p0-p1``; NaN where it does not meet it or either segment is a point.

    This is openCASA's ``distanceBetweenSegments`` (which returns 0 for "does not meet") written
    with vectors, so it works in 3D and does not miss the axis-parallel cases that its
    slope-intercept form drops (a horizontal raw segment under a horizontal average segment).
    Broadcasts over leading dimensions.
    """
    u = p1 - p0
    v = q1 - q0
    m = 0.5 * (q0 + q1)
    uv = np.sum(u * v, axis=-1)
    vv = np.sum(v * v, axis=-1)
    uu = np.sum(u * u, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sum((m - p0) * v, axis=-1) / uv
    # the tolerance keeps hits exactly on a raw vertex (integer pixel data) from rounding away
    hit = (uv != 0) & (vv > 0) & (uu > 0) & (s >= -_ON_SEGMENT) & (s <= 1 + _ON_SEGMENT)
    x = p0 + np.where(hit, s, 0.0)[..., None] * u
    return np.where(hit, np.linalg.norm(x - m, axis=-1), np.nan)
