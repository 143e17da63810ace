"""Precession axis n and roll per beat from the head axes: the starting values.

Method. For a swimmer whose beat-averaged motion is a screw (every steady beat), the head
frame obeys ``R(t + m T) = Rot(n, m theta) R(t)`` for whole beats ``m``: one beat later
every head axis has turned by the same rotation about the precession axis. So every
lagged difference ``d_i(t) = xi_i(t + m T) - xi_i(t)`` is perpendicular to n: n is the
eigenvector of the smallest eigenvalue of the scatter matrix ``sum_t sum_i d_i d_i^T``.
It needs only the axes that are known (all three, or xi3 alone), and isotropic
measurement noise adds a multiple of the identity to the scatter matrix. The lag ``m`` is
chosen so that ``m theta`` is near 180 degrees, where the differences are largest.

The roll per beat theta is the rotation about n between the components of the axes
perpendicular to n at pairs of whole beats (:func:`stroboscopic_roll`), modulo 2 pi.

The lags here are whole numbers of samples, so at a non-integer number of samples per beat
both are slightly off; they are the starting point of the phase-continuous refinement in
:mod:`spermtrack.observables.phase`, which also gives psi.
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
    """Scatter matrix ``sum_t sum_i d_i(t) d_i(t)^T`` (B, 3, 3) of differences (B, N, A, 3).

    One matrix product per track over all ``N A`` differences (7 times faster than summing
    per-sample outer products).
    """
    flat = d.reshape(d.shape[0], -1, 3)
    return np.matmul(np.swapaxes(flat, 1, 2), flat)


def axis_from_scatter(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit eigenvector of the smallest eigenvalue of ``S`` (..., 3, 3), and the eigenvalues (ascending)."""
    w, v = np.linalg.eigh(S)
    return v[..., :, 0], w


def lagged_roll_products(z: np.ndarray, z_conj: np.ndarray, lag: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Per-pair roll products ``sum_i conj(z_i(j)) z_i(j + lag)`` (B, N), complex.

    ``z`` (B, N, A): ``z_i = u_i + i w_i``, the part of xi_i perpendicular to n from the axis
    components on ``(u, w, n)``; ``z_conj`` its conjugate (formed once for every lag). For
    whole-beat lags of a steady swimmer ``z_i(j + lag) = exp(i m theta) z_i(j)`` exactly, so
    the argument of the sum over pairs is ``m theta`` (mod 2 pi), weighted by ``|z_i|^2``:
    samples where an axis passes close to n (where its azimuth is ill-defined, e.g. xi3 with
    small psi3 and noise) count little, and independent noise at the two ends of a pair
    averages out. Pairs not in ``use`` or running past the end are zero.
    """
    from .sampling import shifted

    later, valid = shifted(z, lag)
    prod = z_conj * later
    total = prod[..., 0]  # the sum over the axes, in order (the same sums as .sum(-1), faster for few axes)
    for a in range(1, prod.shape[-1]):
        total = total + prod[..., a]
    return np.where(valid & use, total, 0.0)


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
    z = comp[..., 0] + 1j * comp[..., 1]  # (B, N, A), once for every lag
    z_conj = np.conj(z)
    prod = lagged_roll_products(z, z_conj, np.maximum(np.rint(spb), 1).astype(int), use)
    theta = np.angle(prod.sum(1))
    while (m < m_final).any():
        m = np.minimum(2 * m, m_final)
        prod = lagged_roll_products(z, z_conj, np.rint(m * spb).astype(int), use)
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


