"""Regularized Stokeslet kernel (Cortez, Fauci & Medovikov 2005) and its nearest-neighbour blocks.

Viscosity 1.  With r = x − X and blob φε = 15ε⁴ / (8π (r² + ε²)^{7/2}),

    G_ε(x, X) = [(r² + 2ε²) I + r rᵀ] / (8π (r² + ε²)^{3/2}),

so that u(x) = Σ_q G_ε(x, X_q) F_q is the velocity due to point forces F_q (force on the fluid).
"""
from __future__ import annotations

import numpy as np

__all__ = ["stokeslet", "stokeslet_matrix", "nn_block"]


def stokeslet(x: np.ndarray, X: np.ndarray, eps: float) -> np.ndarray:
    """Regularized Stokeslet tensors between field points and source points.

    Parameters
    ----------
    x : (n, 3) array
        Field points [L].
    X : (Q, 3) array
        Source (quadrature) points [L].
    eps : float
        Regularisation length ε [L].

    Returns
    -------
    (n, Q, 3, 3) array
        G_ε(x_i, X_q) [1/(viscosity·L)].
    """
    r = x[:, None, :] - X[None, :, :]
    r2 = np.einsum("nqi,nqi->nq", r, r)
    e2 = eps * eps
    inv = 1.0 / (8 * np.pi * (r2 + e2) ** 1.5)
    G = (inv[..., None, None] * r[..., :, None]) * r[..., None, :]
    iso = (r2 + 2 * e2) * inv
    for a in range(3):
        G[..., a, a] += iso
    return G


def stokeslet_matrix(x: np.ndarray, X: np.ndarray, eps: float) -> np.ndarray:
    """Dense (3n, 3Q) matrix S with S[3i+a, 3q+b] = G_ε(x_i, X_q)_ab (point-major ordering)."""
    G = stokeslet(x, X, eps)
    n, Q = G.shape[:2]
    return G.transpose(0, 2, 1, 3).reshape(3 * n, 3 * Q)


def nn_block(x: np.ndarray, X: np.ndarray, w: np.ndarray, starts: np.ndarray,
             eps: float, out: np.ndarray | None = None) -> np.ndarray:
    """The nearest-neighbour block S(x, X) · ν · diag(w), reduced onto force points.

    Parameters
    ----------
    x : (..., n, 3) array
        Field (force) points [L].
    X : (..., Q, 3) array
        Quadrature points, **sorted by owner** (all points owned by force point 0 first, ...).
    w : (..., Q) array
        Quadrature weights (area or length elements) [L² or L].
    starts : (N,) int array
        Index of the first quadrature point owned by each force point (every force point must
        own at least one, see :func:`sim.geometry.check_ownership`).
    eps : float
        Regularisation length ε [L].

    out : (..., 3n, 3N) array, optional
        C-contiguous array to write the result into (returned).

    Returns
    -------
    (..., 3n, 3N) array
        Velocity at ``x`` per unit force density at the N force points: entry [3i+a, 3j+b] is
        Σ_{q owned by j} G_ε(x_i, X_q)_ab w_q.  Equivalent to
        ``stokeslet_matrix(x, X) @ kron(diag(w) ν, I3)``, without forming ν.  Leading
        dimensions (e.g. beat phases) broadcast between ``x``, ``X`` and ``w``.
    """
    # Pad every owner group to the largest group size g (the padding repeats a point of the
    # group with weight 0) and work on (..., g, n, N) arrays, one per component: each owner's
    # sum is then a sum over the leading axis (contiguous (n, N) slices), far cheaper than
    # np.add.reduceat over many short segments.  The isotropic part and the six distinct
    # r_a r_b terms are reduced.
    x, X, w = np.asarray(x, float), np.asarray(X, float), np.asarray(w, float)
    starts = np.asarray(starts)
    Q, N, n = X.shape[-2], len(starts), x.shape[-2]
    counts = np.diff(np.append(starts, Q))
    k = np.arange(int(counts.max()))[:, None]
    idx = starts[None, :] + np.minimum(k, counts[None, :] - 1)  # (g, N)
    Xp = X[..., idx, :]  # (..., g, N, 3)
    wp = np.where(k < counts[None, :], w[..., idx], 0.0) * (1.0 / (8 * np.pi))  # (..., g, N)
    d = [x[..., None, :, None, a] - Xp[..., :, None, :, a] for a in range(3)]  # (..., g, n, N)
    e2 = eps * eps
    dist = d[0] * d[0]
    dist += d[1] * d[1]
    dist += d[2] * d[2]
    dist += e2
    inv = np.sqrt(dist)
    inv *= dist
    np.divide(wp[..., :, None, :], inv, out=inv)  # w / (8 pi (r^2 + eps^2)^(3/2))
    dist += e2
    dist *= inv
    batch = dist.shape[:-3]
    result = np.empty(batch + (3 * n, 3 * N)) if out is None else out
    if result.shape != batch + (3 * n, 3 * N) or not result.flags.c_contiguous:
        raise ValueError(f"nn_block: out must be a C-contiguous array of shape {batch + (3 * n, 3 * N)}")
    out = result.reshape(batch + (n, 3, N, 3))  # a view
    iso = dist.sum(axis=-3)  # (..., n, N)
    for a in range(3):
        da = d[a] * inv
        for b in range(a, 3):
            red = (da * d[b]).sum(axis=-3)
            if b == a:
                red += iso
            out[..., :, a, :, b] = red
            if b != a:
                out[..., :, b, :, a] = red
    return result


_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
