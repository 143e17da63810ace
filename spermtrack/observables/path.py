"""Central axis, progressive speed, helix radius, pitch and wiggle of the head path.

Method. A steady swimmer's head path repeats itself one beat later moved by a
fixed rigid motion G (a screw: rotation about the central axis plus advance along it;
cf. Crenshaw's helical-swimming theorem): ``x(t + m T) = G^m x(t)``. G is fitted to the
path by matching every sample with the sample ``m`` whole beats later (Kabsch least
squares), which is exact for a steady swimmer and uses every sample; the screw axis of
G is the central axis, its advance per beat the progressive speed. When G does not
rotate (straight ribbon) the central axis is the line through the centroid along the
advance.

Distances from the central axis and the head path seen from the average path's frame
are exactly beat-periodic for a screw motion; they are averaged per beat-phase
bin before taking maxima, so position noise is averaged away before the envelope is
read off:

* ``helix_radius``: the transverse envelope r, largest (bin-mean) distance of the head
  from the central axis;
* average path: seen from the frame that follows it (the screw flow that turns by the roll
  wrapped into (-180, 180] deg per beat and advances with the cell) the head path is
  beat-periodic; its mean is the wiggle centre. ``average_path_radius`` is the distance of
  that centre from the axis, ``wiggle_amplitude`` the largest (bin-mean) distance of the head
  from it (the simulator's definitions, so estimates and exact values compare directly);
* ``dT_tra``: 360 deg / |wrapped roll| beats, the head centre's revolution (the slow branch:
  near a full counter-rotation per beat the head axes orbit about once per beat while the
  head centre revolves slowly);
* ``pitch``: advance along the axis per revolution of the head centre (inf without rotation);
* ``kappa_swim``: curvature of the average path (a helix of radius ``average_path_radius``
  and ``pitch``): ``R / (R^2 + (pitch / 2 pi)^2)``, ``1 / R`` for planar circular swimming and
  0 for straight swimming;
* ``path_torsion``: torsion of the average path, ``sign(roll) (pitch / 2 pi) / (R^2 + (pitch /
  2 pi)^2)`` (right-handed positive), 0 for planar circular and for straight swimming.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def lagged_pair_sums(x: np.ndarray, lag: np.ndarray, use: np.ndarray, edges: np.ndarray):
    """Per-block sums for the Kabsch fit of ``x(j) -> x(j + lag)``.

    Parameters
    ----------
    x : (B, N, 3) positions (centred per track for numerical stability).
    lag : (B,) lag in samples.
    use : (B, N) bool, pair starts to use.
    edges : (B, G + 1) contiguous sample ranges of the G blocks (pairs grouped by start).

    Returns
    -------
    count (B, G), sx (B, G, 3), sy (B, G, 3), sxy (B, G, 3, 3) with ``sxy = sum x y^T``.
    """
    from .sampling import block_products, shifted

    y, valid = shifted(x, lag)
    ok = (valid & use)[..., None].astype(float)
    # [ok, ok x]^T [1, y] per block: count, sy (first row), sx (first column), sxy
    M = block_products(np.concatenate([ok, x * ok], axis=2), np.concatenate([np.ones_like(ok), y], axis=2), edges)
    return M[..., 0, 0], M[..., 1:, 0], M[..., 0, 1:], M[..., 1:, 1:]


def pair_sum_influence(x: np.ndarray, resid: np.ndarray, lag: np.ndarray, use: np.ndarray, edges: np.ndarray):
    """Per-block first-order change of the Kabsch sums caused by each sample's noise.

    Sample k is the start of pair k (``x``) and the end of pair ``k - lag`` (``y``); its
    noise ``resid[k]`` changes ``sx`` and ``sxy = sum x y^T`` through the first and ``sy``
    and ``sxy`` through the second. Both are credited to the block of sample k, so a
    replicate resamples each sample's noise once. Returns ``(count, sx, sy, sxy)``
    influences per block (count: zeros).
    """
    from .sampling import block_products, shifted

    B, N, _ = x.shape
    y, valid = shifted(x, lag)
    start = valid & use  # pair k exists
    end = np.zeros((B, N), bool)  # pair k - lag exists
    xprev = np.zeros_like(x)
    for b in range(B):
        L = int(lag[b])
        if 0 < L < N:
            end[b, L:] = start[b, : N - L]
            xprev[b, L:] = x[b, : N - L]
    r_s = resid * start[..., None]
    r_e = resid * end[..., None]
    one = np.ones((B, N, 1))
    # [1, r_s, xprev]^T [1, y, r_e] per block: sum r_s (column 0), sum r_e (row 0), and
    # dsxy = sum r_s y^T + sum xprev r_e^T (two diagonal blocks)
    M = block_products(np.concatenate([one, r_s, xprev], axis=2), np.concatenate([one, y, r_e], axis=2), edges)
    return (np.zeros(M.shape[:2]), M[..., 1:4, 0], M[..., 0, 4:7], M[..., 1:4, 1:4] + M[..., 4:7, 4:7])


def kabsch(count, sx, sy, sxy) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid motion ``y ~ R x + t`` from sums (any leading shape).

    Returns ``R`` (..., 3, 3) and ``t`` (..., 3).
    """
    n = np.maximum(count, 1)[..., None]
    mx, my = sx / n, sy / n
    H = sxy / n[..., None] - mx[..., :, None] * my[..., None, :]
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("...ji,...kj->...ik", Vt, U)))
    D = np.ones(U.shape[:-1])
    D[..., -1] = np.where(d == 0, 1, d)
    R = np.einsum("...ji,...j,...kj->...ik", Vt, D, U)
    t = my - np.einsum("...ij,...j->...i", R, mx)
    return R, t


def screw(R: np.ndarray, t: np.ndarray, straight_deg: float = 0.05, rotvec: np.ndarray | None = None):
    """Screw decomposition of rigid motions ``x -> R x + t`` (leading shape S), ``R`` rotation matrices.

    ``rotvec`` (S, 3), optional: the rotation vectors of ``R``, when the caller has them.

    Returns
    -------
    axis : (S, 3) unit axis, oriented along the advance (``axis . t >= 0``).
    angle : (S,) signed rotation about ``axis`` [rad], in [-pi, pi].
    advance : (S,) translation along the axis.
    point : (S, 3) point of the axis closest to the origin (NaN when straight).
    straight : (S,) bool, rotation below ``straight_deg``: axis = direction of t.
    """
    shape = R.shape[:-2]
    # R is a rotation (Kabsch fits are orthogonal to round-off): no re-orthogonalisation, 17 x faster
    rv = (Rotation.from_matrix(R.reshape(-1, 3, 3), assume_valid=True).as_rotvec().reshape(shape + (3,)) if rotvec is None
          else np.asarray(rotvec, float))
    ang = np.linalg.norm(rv, axis=-1)
    straight = ang < np.radians(straight_deg)
    with np.errstate(invalid="ignore", divide="ignore"):
        ax_rot = rv / ang[..., None]
        ax_t = t / np.linalg.norm(t, axis=-1, keepdims=True)
    axis = np.where(straight[..., None], ax_t, ax_rot)
    s = np.sign(np.einsum("...i,...i->...", axis, t))
    s = np.where(s == 0, 1, s)
    axis = axis * s[..., None]
    angle = np.einsum("...i,...i->...", rv, axis)
    advance = np.einsum("...i,...i->...", t, axis)
    t_perp = t - advance[..., None] * axis
    M = np.eye(3) - R + axis[..., :, None] * axis[..., None, :]
    with np.errstate(invalid="ignore"):
        point = np.linalg.solve(np.where(straight[..., None, None], np.eye(3), M), t_perp[..., None])[..., 0]
    point = np.where(straight[..., None], np.nan, point)
    return axis, angle, advance, point, straight


def swim_curvature_torsion(average_path_radius, pitch, turn, straight):
    """Curvature and torsion [1/length] of the average path, a helix of radius R and pitch p.

    With c = p / 2 pi (advance per radian of revolution, signed along the axis):
    ``kappa_swim = R / (R^2 + c^2)`` and ``path_torsion = sign(turn) c / (R^2 + c^2)``,
    i.e. R w^2 / (R^2 w^2 + v^2) and w v / (R^2 w^2 + v^2) for a helix turning by w while
    advancing v (the simulator's exact values, ``sim.simulate.helix_curvature_torsion``);
    torsion positive for a right-handed helix. Planar circular swimming (p = 0) gives 1 / R
    and 0, straight swimming (``straight`` or p = inf) 0 and 0.

    Parameters
    ----------
    average_path_radius : array_like
        R [length].
    pitch : array_like
        Advance along the central axis per revolution of the average path [length], signed
        like the advance (inf without revolution).
    turn : array_like
        Revolution per beat about the central axis [rad], signed (right-handed about the axis
        the advance is measured along); only its sign is used.
    straight : array_like of bool
        No rotation: curvature and torsion 0.

    Returns
    -------
    kappa, torsion : arrays [1/length]
    """
    r = np.abs(np.asarray(average_path_radius, float))
    c = np.asarray(pitch, float) / (2 * np.pi)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        den = r * r + c * c
        inf = np.isinf(c)
        k = np.where(inf, 0.0, r / den)
        tau = np.where(inf, 0.0, np.sign(np.asarray(turn, float)) * c / den)
    return np.where(straight, 0.0, k), np.where(straight, 0.0, tau)


def swim_curvature(average_path_radius, pitch, straight, planar_tol: float = 0.05):
    """kappa_swim [1/length]: curvature of the average path, a helix of radius R and pitch p.

    kappa = R / (R^2 + (p / 2 pi)^2): ``1 / R`` for planar circular swimming (p = 0), 0 for
    straight swimming, continuous in between (the simulator's exact value). ``planar_tol`` is
    kept for compatibility and unused. See :func:`swim_curvature_torsion`.
    """
    return swim_curvature_torsion(average_path_radius, pitch, 1.0, straight)[0]
