"""Precession axis n, roll per beat and tilt angles psi from the head axes.

Method. For a swimmer whose beat-averaged motion is a screw (every steady
beat), the head frame obeys ``R(t + m T) = Rot(n, m theta) R(t)`` for whole beats ``m``:
one beat later every head axis has turned by the same rotation about the precession
axis. So every lagged difference ``d_i(t) = xi_i(t + m T) - xi_i(t)`` is perpendicular
to n, exactly, whatever the beat wobble: n is the eigenvector of the smallest eigenvalue
of the scatter matrix ``sum_t sum_i d_i d_i^T``. It needs only the axes that are known
(all three, or xi3 alone), and isotropic measurement noise adds a multiple of the
identity to the scatter matrix, which leaves the eigenvector unbiased. (The
alternatives -- the axis that makes ``xi_i . n`` most nearly constant, or the mean
rotation vector -- are biased by the beat wobble on finite tracks: ``xi_i . n`` is only
beat-periodic, not constant.) The lag ``m`` is chosen so that ``m theta`` is near 180
degrees, where the differences are largest.

The roll per beat theta is the rotation about n between the components of the axes
perpendicular to n at pairs of whole beats (:func:`stroboscopic_roll`): exact modulo
2 pi, and robust where an axis passes close to n (its azimuth is then noise; xi3 with a
small psi3 does so every beat). The whole turns per beat need the axes followed
continuously through the beat, and only the full orientation fixes them.

psi_i is the time average over whole beats of ``angle(xi_i, n)`` (``xi_i . n`` is
exactly beat-periodic): samples are averaged per beat-phase bin first (so noise is
averaged before the non-linear arccos), the bin means of ``xi_i . n`` are divided by the
mean shrinkage ``c_i = E[cos(noise angle)]`` of a noisy unit vector (measured from the
spread of the axes in the frame co-rotating with the precession), and psi_i is the mean
over bins of their arccos.
"""
from __future__ import annotations

import numpy as np


def lagged_differences(axes: np.ndarray, lag: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Lagged axis differences ``d_i(j) = xi_i(j + lag) - xi_i(j)`` (B, N, A, 3).

    ``axes`` (B, N, A, 3) unit head axes (A = 3 full orientation, 1 for xi3 only), ``lag``
    (B,) in samples, ``use`` (B, N) pair starts to keep; pairs not kept or running past
    the end are zero.
    """
    from .sampling import shifted

    later, valid = shifted(axes, lag)
    d = later - axes
    d[~(valid & use)] = 0.0
    return d


def scatter(d: np.ndarray) -> np.ndarray:
    """Per-sample scatter ``sum_i d_i d_i^T`` (B, N, 3, 3) of differences (B, N, A, 3)."""
    return np.matmul(np.swapaxes(d, 2, 3), d)


def axis_influence(d: np.ndarray, lag: np.ndarray, eigvec: np.ndarray, eigval: np.ndarray,
                   resid: np.ndarray) -> np.ndarray:
    """First-order change of the precession axis caused by each sample's noise (B, N, 3).

    A sample enters two lagged pairs (as the start of one and the end of another), so
    pairs are not independent; the influence of sample j combines both,
    ``e_i(j) = d_i(j - lag) - d_i(j)``, and perturbation theory of the smallest
    eigenvector gives ``delta n = sum_k v_k (v_k . e_i) r_i / (lambda_0 - lambda_k)``
    with ``r_i(j)`` the noise of ``xi_i . n`` (residual from its beat-phase mean).
    Summed over blocks and resampled, these give the bootstrap spread of n.
    """
    B, N = d.shape[:2]
    back = np.zeros_like(d)
    for b in range(B):
        L = int(lag[b])
        if 0 < L < N:
            back[b, L:] = d[b, : N - L]
    e = back - d  # (B, N, A, 3)
    V = eigvec[:, :, 1:]  # (B, 3, 2)
    proj = np.matmul(e.reshape(B, -1, 3), V).reshape(B, N, -1, 2)  # (B, N, A, 2)
    coef = (proj * resid[..., None]).sum(2) / (eigval[:, None, :1] - eigval[:, None, 1:])  # (B, N, 2)
    return np.matmul(coef, np.swapaxes(V, 1, 2))


def axis_from_scatter(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit eigenvector of the smallest eigenvalue of ``S`` (..., 3, 3), and the eigenvalues (ascending)."""
    w, v = np.linalg.eigh(S)
    return v[..., :, 0], w


def lagged_roll_products(comp: np.ndarray, lag: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Per-pair roll products ``sum_i conj(z_i(j)) z_i(j + lag)`` (B, N), complex.

    ``comp`` (B, N, A, 3): axis components on ``(u, w, n)``, ``z_i = u_i + i w_i`` the part
    of xi_i perpendicular to n. For whole-beat lags of a steady swimmer ``z_i(j + lag) =
    exp(i m theta) z_i(j)`` exactly, so the argument of the sum over pairs is ``m theta``
    (mod 2 pi), weighted by ``|z_i|^2``: samples where an axis passes close to n (where its
    azimuth is ill-defined, e.g. xi3 with small psi3 and noise) count little, and
    independent noise at the two ends of a pair averages out. Pairs not in ``use`` or
    running past the end are zero.
    """
    from .sampling import shifted

    z = comp[..., 0] + 1j * comp[..., 1]  # (B, N, A)
    later, valid = shifted(z, lag)
    return np.where(valid & use, (np.conj(z) * later).sum(-1), 0.0)


def stroboscopic_roll(comp: np.ndarray, spb: np.ndarray, use: np.ndarray, m_final: np.ndarray):
    """Roll per beat [rad] about n, modulo 2 pi, from whole-beat lagged pairs.

    The lag-one-beat products give ``theta`` in (-pi, pi]; lags of 2, 4, ... beats up to
    ``m_final`` (B,) refine it, each step choosing the branch of ``arg / m`` nearest the
    previous value (the error of each step is far below ``pi / m``). Returns ``theta``
    (B,) and the per-pair products at the final lag (B, N) for the bootstrap. The
    number of whole turns per beat is not visible at whole-beat lags (see
    :func:`spermtrack.observables.batch.orientation`).
    """
    m_final = np.maximum(np.asarray(m_final, int), 1)
    m = np.ones_like(m_final)
    prod = lagged_roll_products(comp, np.maximum(np.rint(spb), 1).astype(int), use)
    theta = np.angle(prod.sum(1))
    while (m < m_final).any():
        m = np.minimum(2 * m, m_final)
        prod = lagged_roll_products(comp, np.rint(m * spb).astype(int), use)
        ang = np.angle(prod.sum(1))
        theta = (ang + 2 * np.pi * np.rint((theta * m - ang) / (2 * np.pi))) / m
    return theta, prod


def best_lag_beats(phi1: np.ndarray, m_max: np.ndarray, cap: int = 200) -> np.ndarray:
    """Smallest number of whole beats ``m <= m_max`` whose rotation ``m phi1`` is within 90 % of the best |sin(m phi1 / 2)|^2."""
    m = np.arange(1, cap + 1)[None, :]
    score = np.sin(0.5 * m * phi1[:, None]) ** 2
    score = np.where(m <= np.maximum(m_max, 1)[:, None], score, -1)
    best = score.max(axis=1, keepdims=True)
    return 1 + np.argmax(score >= 0.9 * best, axis=1)


def perpendicular_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``u, w`` with ``(u, w, n)`` right-handed, for (B, 3) unit ``n``."""
    helper = np.where(np.abs(n[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(helper, n)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(n, u)


def components(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Components of vectors ``v`` (B, N, ..., 3) on the right-handed basis ``(u, w, n)`` of each track."""
    u, w = perpendicular_basis(n)
    basis = np.stack([u, w, n], axis=-1)  # (B, 3, 3), columns u w n
    B = v.shape[0]
    return np.matmul(v.reshape(B, -1, 3), basis).reshape(v.shape)


def corotating_bin_sums(comp: np.ndarray, roll_per_sample: np.ndarray, bins: np.ndarray, n_bins: int) -> np.ndarray:
    """Beat-phase bin sums of the axes seen from the frame turning about n at the roll rate.

    ``comp`` (B, N, A, 3): components on ``(u, w, n)``; turning the frame about n by
    ``-roll j`` multiplies ``u + i w`` by ``exp(-i roll j)`` and leaves the n component.
    Returns (B, n_bins, A, 3) with components (u, w, n).
    """
    from .sampling import grouped_sum

    B, N, A, _ = comp.shape
    ph = np.exp(-1j * roll_per_sample[:, None] * np.arange(N)[None, :])[:, :, None]
    z = (comp[..., 0] + 1j * comp[..., 1]) * ph
    stacked = np.concatenate([z.real, z.imag, comp[..., 2]], axis=2)  # (B, N, 3A)
    s = grouped_sum(stacked, bins, n_bins)
    return np.stack([s[..., :A], s[..., A:2 * A], s[..., 2 * A:]], axis=-1)


def shrinkage(bin_sum: np.ndarray, bin_count: np.ndarray) -> np.ndarray:
    """Mean length ``c = E[cos(noise angle)]`` of noisy unit vectors from co-rotating bin sums.

    ``bin_sum`` (B, nb, A, 3), ``bin_count`` (B, nb). Uses ``E|mean|^2 = c^2 + (1 - c^2)/n``
    per bin (unbiased for the finite bin counts). Returns (B, A), clipped to [0.5, 1].
    """
    n = bin_count[:, :, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        m2 = (bin_sum**2).sum(axis=-1) / n**2
        c2 = (m2 - 1 / n) / (1 - 1 / n)
    use = n >= 2
    c2 = np.where(use, c2, 0.0)
    wsum = np.where(use, n, 0.0).sum(axis=1)
    c2m = (c2 * np.where(use, n, 0.0)).sum(axis=1) / np.maximum(wsum, 1)
    c = np.sqrt(np.clip(c2m, 0.25, 1.0))
    return np.where(wsum > 0, c, 1.0)


def tilt_angles(bin_sum: np.ndarray, bin_count: np.ndarray, n: np.ndarray, c: np.ndarray,
                var: np.ndarray | None = None) -> np.ndarray:
    """psi_i [deg]: mean over beat-phase bins of ``arccos(mean(xi_i . n) / c_i)``.

    ``bin_sum`` (..., nb, A, 3) lab-frame bin sums of the axes, ``bin_count`` (..., nb),
    ``n`` (..., 3), ``c`` (..., A). Empty bins are skipped. ``var`` (..., nb, A), optional:
    variance of each bin's ``mean(xi_i . n) / c_i``; then the second-order bias of the
    arccos, ``-x v / (2 (1 - x^2)^{3/2})``, is removed (capped at the bin's own standard
    error, and skipped where that error exceeds half the angle: there the expansion fails).
    Returns (..., A).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        cosv = np.clip(np.einsum("...kai,...i->...ka", bin_sum, n) / bin_count[..., None] / c[..., None, :], -1, 1)
        ang = np.arccos(cosv)
        if var is not None:
            s2 = np.maximum(1 - cosv**2, 1e-12)
            corr = 0.5 * cosv * var / s2**1.5
            se = np.sqrt(var / s2)  # first-order standard error of the bin's angle
            ang = ang + np.where(se < 0.5 * ang, np.clip(np.nan_to_num(corr), -se, se), 0.0)
        ang = np.degrees(ang)
    ok = bin_count[..., None] > 0
    return np.where(ok, ang, 0).sum(axis=-2) / np.maximum(ok.sum(axis=-2), 1)
