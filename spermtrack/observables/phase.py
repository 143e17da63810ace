"""Phase-continuous fits of beat-periodic signals (used by :mod:`.batch` for n, the roll and psi).

A steady swimmer's head frame obeys ``R(t) = Rot(n, omega t) G(phi(t))`` with ``G``
periodic in the beat phase ``phi = t / T`` and ``omega`` the roll rate about the precession
axis n. Seen from the frame turning about n at ``omega``, every head axis is a periodic
function of the beat phase. This module fits those periodic functions by linear least
squares on a basis of the *continuous* beat phase, so no sample is ever assigned to a
rounded phase bin and no lag is rounded to whole samples:

* the basis is a Fourier series in the beat phase with as many harmonics as the sample
  phases resolve (at most ``(max_terms - 1) / 2``); when the sample phases fall on only
  ``p <= max_terms`` distinct values (a rational number of samples per beat ``p / q``, e.g.
  3.5 = 7/2), it is the trigonometric interpolant through those ``p`` phase nodes;
* time averages of non-linear functions of the fit (the arccos that gives psi) are taken on
  a uniform grid of ``N_EVAL`` phases, so a tilt angle whose axis passes close to n within
  the beat (a sharp, kinked angle curve) is averaged correctly.

:func:`refine` then finds the precession axis and the roll per beat that make the co-rotating
axes most nearly periodic (Gauss-Newton on the residual sum of squares, the periodic
coefficients profiled out), which removes the bias that whole-sample lags leave at a
non-integer number of samples per beat.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_TERMS = 21  # basis size cap: 10 harmonics, or 21 phase nodes
N_EVAL = 64  # uniform phases for time averages on a Fourier basis


@dataclass
class PhaseBasis:
    """Per-track periodic basis of a batch.

    X : (B, N, P) basis functions at every sample (zero outside the whole-beat window); ``P``
        is the largest basis of the batch (at most ``MAX_TERMS``).
    E : (B, M, P) basis at the phases the time averages are taken on.
    w : (B, M) quadrature weights of those phases (sum 1; 0 for padding).
    n_terms : (B,) basis functions in use (P of a track; the rest are zero padding).
    nodes : (B,) number of distinct sample phases (0 when the phases do not repeat).
    """

    X: np.ndarray
    E: np.ndarray
    w: np.ndarray
    n_terms: np.ndarray
    nodes: np.ndarray

    def take(self, rows) -> "PhaseBasis":
        """The basis of the tracks ``rows`` (an index or slice along the batch)."""
        return PhaseBasis(self.X[rows], self.E[rows], self.w[rows], self.n_terms[rows], self.nodes[rows])

    def gram(self, weights: np.ndarray | None = None) -> np.ndarray:
        """``X^T X`` (B, P, P), with the unused (padding) terms on a unit diagonal."""
        X = self.X if weights is None else self.X * weights[..., None]
        G = np.matmul(np.swapaxes(X, 1, 2), self.X)
        P = self.X.shape[2]
        pad = np.arange(P)[None, :] >= self.n_terms[:, None]
        G[:, np.arange(P), np.arange(P)] += pad
        return G


def phase_nodes(spb: float, n: int, max_nodes: int, tol: float = 0.05) -> int:
    """Number ``p`` of distinct sample phases when samples ``0..n-1`` fall within ``tol`` node widths of ``p`` nodes, else 0."""
    j = np.arange(n)
    for q in range(1, max_nodes + 1):
        p = int(round(q * spb))
        if p > max_nodes:
            break
        if p < 1:
            continue
        x = j / spb * p
        if np.max(np.abs(x - np.rint(x))) < tol:
            return p
    return 0


def basis(n_samples: int, spb: np.ndarray, J: np.ndarray, max_terms: int = MAX_TERMS,
          n_eval: int = N_EVAL) -> PhaseBasis:
    """Periodic basis of every track (B,) with ``spb`` samples per beat, over samples ``0 .. J-1``."""
    B = len(spb)
    j = np.arange(n_samples)
    X = np.zeros((B, n_samples, max_terms))
    E = np.zeros((B, n_eval, max_terms))
    w = np.full((B, n_eval), 1.0 / n_eval)
    n_terms = np.zeros(B, int)
    nodes = np.zeros(B, int)
    done: dict = {}  # tracks with the same sampling share a basis (one sidecar beat frequency, equal lengths)
    for b in range(B):
        Jb = int(J[b])
        key = (float(spb[b]), Jb)
        if key in done:
            X[b], E[b], n_terms[b], nodes[b] = X[done[key]], E[done[key]], n_terms[done[key]], nodes[done[key]]
            continue
        done[key] = b
        phi = j[:Jb] / spb[b]
        p = phase_nodes(float(spb[b]), Jb, max_terms)
        if p:  # trigonometric interpolation through the p phase nodes
            H, nyq = (p - 1) // 2, p % 2 == 0
            nodes[b] = p
        else:  # as many harmonics as the sample phases resolve
            nyq = False
            for H in range((max_terms - 1) // 2, 0, -1):
                s = np.linalg.svd(_fourier(phi, H) / np.sqrt(Jb), compute_uv=False)
                if Jb >= 2 * (2 * H + 1) and s[-1] > 0.2 * s[0] / np.sqrt(2):
                    break
        F = _fourier(phi, H, nyq)
        P = F.shape[1]
        X[b, :Jb, :P] = F
        E[b, :, :P] = _fourier(np.arange(n_eval) / n_eval, H, nyq)
        n_terms[b] = P
    # padding only up to the batch's largest basis: every product and solve scales with it
    P = max(int(n_terms.max(initial=1)), 1)
    return PhaseBasis(np.ascontiguousarray(X[:, :, :P]), np.ascontiguousarray(E[:, :, :P]), w, n_terms, nodes)


def _fourier(phi: np.ndarray, H: int, nyquist: bool = False) -> np.ndarray:
    """Columns 1, cos, sin of harmonics 1..H of the beat phase ``phi`` [beats] (+ cos of harmonic H + 1).

    The harmonics come from the first by angle addition (two trigonometric calls per sample
    instead of 2 H; the error grows by about one unit of round-off per harmonic).
    """
    c1, s1 = np.cos(2 * np.pi * phi), np.sin(2 * np.pi * phi)
    cols = [np.ones_like(phi)]
    c, s = np.ones_like(phi), np.zeros_like(phi)
    for _ in range(H):
        c, s = c * c1 - s * s1, s * c1 + c * s1
        cols += [c, s]
    if nyquist:
        cols.append(c * c1 - s * s1)
    return np.stack(cols, axis=-1)


def solve(G: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``G^-1 rhs`` for (..., P, P) and (..., P, D), with a tiny ridge for safety."""
    P = G.shape[-1]
    tr = np.trace(G, axis1=-2, axis2=-1)[..., None, None] / P
    return np.linalg.solve(G + 1e-10 * tr * np.eye(P), rhs)


def project_out_last(pb: PhaseBasis, Ginv: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Residual ``(I - H) y`` of ``y`` (B, D, N), samples last, from its least-squares periodic fit."""
    fit = np.matmul(np.matmul(np.matmul(y, pb.X), np.swapaxes(Ginv, 1, 2)), np.swapaxes(pb.X, 1, 2))
    return y - fit


def sample_last(axes: np.ndarray) -> np.ndarray:
    """Head axes (B, N, A, 3) laid out as (B, 3, A, N), samples last, for :func:`corotating_many`."""
    return np.ascontiguousarray(np.transpose(axes, (0, 3, 2, 1)))


def corotating_many(axes_t: np.ndarray, n: np.ndarray, u_ref: np.ndarray, roll_per_sample: np.ndarray,
                    which: np.ndarray | None = None) -> np.ndarray:
    """Components (B, S, 3A, N) of the head axes in ``S`` frames turning about ``n``, samples last.

    ``axes_t`` (B, 3, A, N) from :func:`sample_last`, ``n`` (S, B, 3). Frame ``s`` is
    ``(u, w, n_s)`` with ``u`` the part of ``u_ref`` perpendicular to ``n_s`` (smooth in n),
    turned by ``roll`` per sample; rows are ``[Re z_1..z_A, Im z_1..z_A, xi_1.n .. xi_A.n]`` with
    ``z = (u + i w) exp(-i roll j)`` at sample ``j``. ``roll_per_sample`` (S', B): the distinct
    rolls; frame ``s`` turns by ``roll_per_sample[which[s]]`` (default: ``which[s] = s``). One
    matrix product gives the components of every axis on the 3 S frame vectors, each distinct
    turn's cosine and sine are computed once, and every elementwise step runs along the samples.
    """
    B, _, A, N = axes_t.shape
    S = n.shape[0]
    u = u_ref[None] - (u_ref[None] * n).sum(-1, keepdims=True) * n
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    w = np.cross(n, u)
    frames = np.moveaxis(np.stack([u, w, n]), 2, 0)  # (B, 3 [u w n], S, 3)
    comp = np.matmul(frames.reshape(B, 3 * S, 3), axes_t.reshape(B, 3, A * N)).reshape(B, 3, S, A, N)
    cos_t, sin_t = cos_sin_ramp(roll_per_sample.T, N)  # (B, S', N)
    which = np.arange(S) if which is None else np.ravel(which)
    c = cos_t[:, which, None, :]
    s = sin_t[:, which, None, :]
    cu, cw = comp[:, 0], comp[:, 1]  # (B, S, A, N)
    out = np.empty((B, S, 3 * A, N))
    re, im, tmp = out[:, :, :A], out[:, :, A:2 * A], np.empty_like(cu)
    np.multiply(cu, c, out=re)
    re += np.multiply(cw, s, out=tmp)
    np.multiply(cw, c, out=im)
    im -= np.multiply(cu, s, out=tmp)
    out[:, :, 2 * A:] = comp[:, 2]
    return out


#: Samples per block of :func:`cos_sin_ramp` (j = RAMP_BLOCK a + b).
RAMP_BLOCK = 64


def cos_sin_ramp(rate: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``cos(rate j)`` and ``sin(rate j)`` for samples ``j = 0 .. n - 1``: (..., n) each for ``rate`` (...).

    By angle addition over blocks, ``j = 64 a + b``: ``2 (64 + n / 64)`` trigonometric calls per
    rate instead of ``2 n`` (each costs about 12 ns, the products about 1). The values agree
    with ``np.cos(rate * j)`` to the round-off of the angle ``rate * j`` itself (a few 1e-14
    for rolls of a few hundred radians).
    """
    rate = np.asarray(rate, float)
    n_blocks = -(-n // RAMP_BLOCK)
    fine = rate[..., None] * np.arange(RAMP_BLOCK)
    coarse = rate[..., None] * (RAMP_BLOCK * np.arange(n_blocks))
    cf, sf = np.cos(fine)[..., None, :], np.sin(fine)[..., None, :]
    cc, sc = np.cos(coarse)[..., :, None], np.sin(coarse)[..., :, None]
    shape = rate.shape + (n_blocks * RAMP_BLOCK,)
    c = (cc * cf - sc * sf).reshape(shape)[..., :n]
    s = (sc * cf + cc * sf).reshape(shape)[..., :n]
    return c, s


def _axis(n0: np.ndarray, u0: np.ndarray, w0: np.ndarray, p: np.ndarray) -> np.ndarray:
    n = n0 + p[:, :1] * u0 + p[:, 1:2] * w0
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


#: Tracks refined together: the per-sample work arrays of a few tracks stay in the CPU cache
#: (each track is refined on its own, so the result does not depend on it).
REFINE_CHUNK = 4
#: Roll of each of refine's four frames (start, tilt u, tilt w, roll step) among its two distinct rolls.
_SET_ROLLS = np.array([0, 0, 0, 1])
#: Largest Gauss-Newton step [rad, rad per beat] at which the refinement has converged. The
#: convergence is linear, about 100-fold per step, so what is left is about 1e-11 rad: below the
#: round-off of the forward-difference Jacobian (a few 1e-9 relative in the refined columns,
#: ``tests/test_fast_equivalence.py``) and 7 orders of magnitude below the bootstrap errors.
CONVERGED_STEP = 1e-9


def refine(axes: np.ndarray, mask: np.ndarray, pb: PhaseBasis, n0: np.ndarray, theta0: np.ndarray,
           spb: np.ndarray, active: np.ndarray, n_iter: int = 6):
    """Precession axis and roll per beat [rad] that make the co-rotating axes most nearly periodic.

    Gauss-Newton on ``|(I - H) y(n, theta)|^2`` (variable projection: the periodic fit of every
    component is redone at each step), parameters a small tilt of ``n0`` and ``theta``. The
    steps solve normal equations formed from sums over the basis; each track stops after
    ``n_iter`` steps or once its step is below :data:`CONVERGED_STEP` (the convergence is
    linear, about 100-fold per step on noisy tracks, so what is left is about 1e-11), on its
    own: a track's numbers do not depend on the tracks refined with it.
    ``mask`` (B, N): samples in the fit; ``active`` (B,): tracks to refine (others keep the start).

    Returns ``n`` (B, 3), ``theta`` (B,), and per-sample Gauss-Newton terms for the bootstrap:
    ``JJ`` (B, N, 3, 3) and ``Jr`` (B, N, 3) (sums over samples give the normal equations).
    """
    B, N, A, _ = axes.shape
    if B > REFINE_CHUNK:
        parts = [refine(axes[c:c + REFINE_CHUNK], mask[c:c + REFINE_CHUNK], pb.take(slice(c, c + REFINE_CHUNK)),
                        n0[c:c + REFINE_CHUNK], theta0[c:c + REFINE_CHUNK], spb[c:c + REFINE_CHUNK],
                        active[c:c + REFINE_CHUNK], n_iter) for c in range(0, B, REFINE_CHUNK)]
        return tuple(np.concatenate(x) for x in zip(*parts))
    helper = np.where(np.abs(n0[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u0 = np.cross(helper, n0)
    u0 /= np.linalg.norm(u0, axis=1, keepdims=True)
    w0 = np.cross(n0, u0)
    m = mask[:, None, None, :].astype(float)  # (B, 1, 1, N)
    G = pb.gram()
    Ginv = solve(G, np.broadcast_to(np.eye(G.shape[-1]), G.shape).copy())
    G0 = np.matmul(np.swapaxes(pb.X, 1, 2), pb.X)  # X^T X (no padding diagonal)
    par = np.zeros((B, 3))
    par[:, 2] = theta0
    h = np.array([1e-6, 1e-6, 1e-6])
    steps = np.eye(3) * h[:, None]  # the finite-difference steps, one per row
    axes_t = sample_last(axes)

    def corotating_sets(pv):
        """Co-rotating axes (B, 4, D, N) at ``pv`` and at its three forward-difference neighbours."""
        sets = np.concatenate([pv[None], pv[None] + steps[:, None, :]], axis=0)  # (4, B, 3)
        n_s = np.stack([_axis(n0, u0, w0, p) for p in sets])
        rolls = sets[[0, 3], :, 2] / spb[None]  # the tilted frames keep the start's roll
        y = corotating_many(axes_t, n_s, u0, rolls, which=_SET_ROLLS)
        y *= m
        return y

    def resid_and_jacobian(pv):
        """Residual (B, D, N) at ``pv`` and its forward-difference Jacobian (B, 3, D, N), in one pass."""
        y = corotating_sets(pv)
        res = project_out_last(pb, Ginv, y.reshape(B, -1, N)).reshape(y.shape) * m  # (I - H) y
        r = res[:, 0]
        return r, (res[:, 1:] - r[:, None]) / h[None, :, None, None]

    def normal_equations(pv):
        """``J^T J`` (B, 3, 3) and ``J^T r`` (B, 3) at ``pv`` without forming the residuals.

        With ``H = X C X^T`` (``C`` = ``Ginv``), ``a = X^T v`` and ``b = C a`` for every vector
        ``v`` (the residual's ``y`` and the Jacobian's ``dy_k``), ``((I - H) u) . ((I - H) v)
        = u . v - a_u . b_v - b_u . a_v + b_u^T (X^T X) b_v``: the same sums as
        :func:`resid_and_jacobian` gives, from one product with the basis instead of three.
        """
        y = corotating_sets(pv)  # (B, 4, D, N)
        D = y.shape[2]
        # the differences before the sums over samples (as small as the residuals: no round-off
        # of the large sums X^T y divided by the step)
        v = np.concatenate([y[:, :1], (y[:, 1:] - y[:, :1]) / h[None, :, None, None]], axis=1)
        a = np.matmul(v.reshape(B, 4 * D, N), pb.X).reshape(B, 4, D, -1)  # X^T v of every vector
        v = v.reshape(B, 4, -1)
        b = np.matmul(a, np.swapaxes(Ginv, 1, 2)[:, None])
        bG = np.matmul(b, G0[:, None]).reshape(B, 4, -1)
        a, bt = a.reshape(B, 4, -1), np.swapaxes(b.reshape(B, 4, -1), 1, 2)
        ab = np.matmul(a, bt)
        M = np.matmul(v, np.swapaxes(v, 1, 2)) - ab - np.swapaxes(ab, 1, 2) + np.matmul(bG, bt)  # (B, 4, 4): [r, J_1..3]
        JJ = M[:, 1:, 1:]
        return 0.5 * (JJ + np.swapaxes(JJ, 1, 2)), M[:, 1:, 0]

    going = active.copy()  # tracks still taking steps: each stops on its own, whatever its chunk
    for _ in range(n_iter):
        JJ, Jr = normal_equations(par)
        lam = 1e-9 * np.trace(JJ, axis1=1, axis2=2)[:, None, None] + 1e-300
        step = -np.linalg.solve(JJ + lam * np.eye(3), Jr[..., None])[..., 0]
        ok = going & np.isfinite(step).all(1) & (np.abs(step[:, :2]).max(1) < 0.2)
        par = np.where(ok[:, None], par + step, par)
        # converged: the step is at round-off (a refused step would be refused again)
        going &= ok & (np.abs(step).max(1) > CONVERGED_STEP)
        if not going.any():
            break
    r, J = resid_and_jacobian(par)
    # per-sample terms: sums over the components d of J_k J_l and J_k r
    JJn = np.empty((B, N, 3, 3))
    for k in range(3):
        for q in range(k, 3):
            JJn[:, :, k, q] = JJn[:, :, q, k] = (J[:, k] * J[:, q]).sum(1)
    Jrn = np.moveaxis((J * r[:, None]).sum(2), 1, 2)
    return _axis(n0, u0, w0, par), par[:, 2], JJn, Jrn, u0


def mean_arccos(cosv: np.ndarray, var: np.ndarray | None, w: np.ndarray) -> np.ndarray:
    """Weighted time average [deg] of ``arccos(cosv)`` (..., M, A) with weights ``w`` (..., M).

    ``var`` (..., M, A), optional: variance of each ``cosv``; the second-order bias of the
    arccos, ``-x v / (2 (1 - x^2)^{3/2})``, is then removed (capped at the point's own standard
    error, and skipped where that error exceeds half the angle: there the expansion fails).
    """
    cosv = np.clip(cosv, -1, 1)
    ang = np.arccos(cosv)
    if var is not None:
        s2 = np.maximum(1 - cosv**2, 1e-12)
        corr = 0.5 * cosv * var / s2**1.5
        se = np.sqrt(np.maximum(var, 0) / s2)
        ang = ang + np.where(se < 0.5 * ang, np.clip(np.nan_to_num(corr), -se, se), 0.0)
    return np.degrees(np.einsum("...ma,...m->...a", ang, w))
