"""Long-time kinematics from one beat (g(t + 2πn) = Gⁿ g(t)).

The body-frame velocities ``U_b(t)``, ``Omega_b(t)`` of a swimmer with a 2*pi-periodic beat are
themselves 2*pi-periodic, so the rigid motion ``g(t) = (R(t), x(t))`` (body -> lab, from the
identity at ``t = 0``) obeys ``g(t + 2*pi*n) = G**n g(t)`` with ``G = g(2*pi)``. One beat of
integration plus powers of the screw motion ``G`` gives a trajectory of any length.

Pieces (all dimensionless: flagellum length 1, beat phase t in radians):

* :class:`PeriodicVelocities` -- trigonometric (spectral) interpolation of ``M`` equispaced
  samples of ``U_b``, ``Omega_b``;
* :func:`integrate_motion` -- ``dx/dt = R U_b``, ``dR/dt = R [Omega_b]x`` with scipy's DOP853
  (8th order, dense 7th-order output) at tight tolerance. The state is ``(x, R)`` with ``R`` as
  its 9 matrix entries; it leaves SO(3) only by the integration error (~1e-12), and every output
  is projected back onto SO(3) by :meth:`scipy.spatial.transform.Rotation.from_matrix` (nearest
  rotation). A Lie-group integrator would preserve SO(3) exactly, but at tolerance 1e-12 the
  projection error is below everything else, and DOP853 gives error control and dense output
  for free;
* :class:`Screw` -- the screw (Chasles) decomposition of ``G``: axis direction, a point on the
  axis, advance per beat, and the roll per beat **followed continuously through the beat**
  (:func:`continuous_roll`), which may exceed 180 degrees, unlike the angle read off ``G``.
"""
from __future__ import annotations

import functools

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

TWO_PI = 2.0 * np.pi

#: Tolerances of the one-beat integration (relative, absolute).
RTOL, ATOL = 1e-12, 1e-14

#: Below this roll per beat (rad) the swimmer is treated as not rotating (planar beat: periods and pitch are inf).
NO_ROTATION_RAD = 1e-9

VelocityFunction = Callable[[float], tuple[np.ndarray, np.ndarray]]


# ---------------------------------------------------------------------------------------------
# spectral interpolation
# ---------------------------------------------------------------------------------------------
class PeriodicVelocities:
    """Trigonometric interpolant of body-frame velocities sampled at ``M`` equispaced phases.

    Parameters
    ----------
    U, Omega : array_like, shape (M, 3)
        Body-frame translational [L / rad of phase] and angular [1 / rad of phase] velocities
        at the phases ``t_j = 2*pi*j/M``, ``j = 0..M-1``.

    Notes
    -----
    The interpolant is the unique trigonometric polynomial of degree ``M // 2`` through the
    samples (the Nyquist term of even ``M`` as a cosine), evaluated exactly from the FFT
    coefficients. For the analytic velocities of a smooth beat it converges geometrically
    in ``M``.
    """

    def __init__(self, U: np.ndarray, Omega: np.ndarray) -> None:
        samples = np.hstack([np.asarray(U, float), np.asarray(Omega, float)])
        if samples.ndim != 2 or samples.shape[1] != 6 or samples.shape[0] < 3:
            raise ValueError(f"need U and Omega of shape (M, 3) with M >= 3, got {np.shape(U)}, {np.shape(Omega)}")
        self.n_phases = M = samples.shape[0]
        c = np.fft.rfft(samples, axis=0) / M
        c[1:] *= 2.0
        if M % 2 == 0:  # Nyquist term: cos(M/2 t) with its real coefficient once
            c[-1] = c[-1].real / 2.0
        self._coef = c
        self._k = np.arange(c.shape[0], dtype=float)
        # real form for the scalar hot path: v(t) = A cos(k t) + B sin(k t), shapes (6, K)
        self._A = np.ascontiguousarray(c.real.T)
        self._B = np.ascontiguousarray(-c.imag.T)
        self.samples = samples

    @property
    def mean(self) -> tuple[np.ndarray, np.ndarray]:
        """Beat-averaged ``(U_b, Omega_b)`` (the zeroth Fourier mode, exact)."""
        m = self._coef[0].real
        return m[:3].copy(), m[3:].copy()

    def at(self, t: float) -> np.ndarray:
        """All six components ``(U, Omega)`` at one phase ``t`` [rad], as a (6,) array (fast path)."""
        kt = self._k * t
        return self._A @ np.cos(kt) + self._B @ np.sin(kt)

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Velocities at phase(s) ``t`` [rad]: ``(U, Omega)``, each (3,) or (n, 3)."""
        t_arr = np.asarray(t, float)
        e = np.exp(1j * np.multiply.outer(np.atleast_1d(t_arr), self._k))
        v = (e @ self._coef).real
        if t_arr.ndim == 0:
            v = v[0]
        return v[..., :3], v[..., 3:]


# ---------------------------------------------------------------------------------------------
# integration
# ---------------------------------------------------------------------------------------------
#: The constant linear map (U, Omega) -> the 3x4 matrix [U | [Omega]x] (row-major, 12 entries),
#: so that the whole right-hand side is one product R @ [U | [Omega]x].
_RHS_MAP = np.zeros((12, 6))
for _r in range(3):
    _RHS_MAP[4 * _r, _r] = 1.0
for _r, _c, _w, _sign in ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0), (1, 2, 0, -1.0),
                          (2, 0, 1, -1.0), (2, 1, 0, 1.0)):
    _RHS_MAP[4 * _r + 1 + _c, 3 + _w] = _sign  # [Omega]x[r, c] = sign * Omega[w]


def _rhs(velocity: VelocityFunction):
    """Right-hand side of ``dx/dt = R U_b``, ``dR/dt = R [Omega_b]x`` for the 12-vector (x, R)."""
    if isinstance(velocity, PeriodicVelocities):
        # the trigonometric coefficients mapped once onto [U | [Omega]x]: per call one cos, one
        # sin, two mat-vecs and one 3x3 @ 3x4 product
        A, B, k = _RHS_MAP @ velocity._A, _RHS_MAP @ velocity._B, velocity._k

        def generator(t):
            kt = k * t
            return (A @ np.cos(kt) + B @ np.sin(kt)).reshape(3, 4)
    else:
        def generator(t):
            U, Om = velocity(t)
            return (_RHS_MAP @ np.concatenate([np.ravel(U), np.ravel(Om)])).reshape(3, 4)

    def f(t, y):
        P = y[3:].reshape(3, 3) @ generator(t)  # R @ [U | [Omega]x] = [dx/dt | dR/dt]
        out = np.empty(12)
        out[:3] = P[:, 0]
        out[3:].reshape(3, 3)[:] = P[:, 1:]
        return out

    return f


@dataclass
class Motion:
    """Densely integrated rigid motion ``g(t)`` on ``[0, t_end]`` from the identity at t = 0."""

    solution: Callable[[np.ndarray], np.ndarray]  # scipy OdeSolution
    t_end: float
    n_fun_evals: int

    def __call__(self, t) -> tuple[np.ndarray, Rotation]:
        """Positions (n, 3) [L] and orientations (Rotation of n) at phases ``t`` in [0, t_end]."""
        t = np.atleast_1d(np.asarray(t, float))
        y = self._state(t)
        return y[:, :3], Rotation.from_matrix(y[:, 3:].reshape(-1, 3, 3))

    def _state(self, t: np.ndarray) -> np.ndarray:
        """(n, 12) state [x, R row-major] at phases ``t`` in [0, t_end]."""
        if t.size and (t.min() < -1e-12 or t.max() > self.t_end * (1 + 1e-12) + 1e-12):
            raise ValueError(f"phase outside the integrated interval [0, {self.t_end}]")
        return np.atleast_2d(self.solution(np.clip(t, 0.0, self.t_end)).T)

    def positions(self, t) -> np.ndarray:
        """Positions (n, 3) [L] at phases ``t`` in [0, t_end] (no orientations: cheaper)."""
        return self._state(np.atleast_1d(np.asarray(t, float)))[:, :3]

    def matrices(self, t) -> np.ndarray:
        """Rotation matrices (n, 3, 3) body -> lab at phases ``t``, as integrated (orthogonal to
        the integration's accuracy; :meth:`__call__` makes them ``Rotation`` objects)."""
        return self._state(np.atleast_1d(np.asarray(t, float)))[:, 3:].reshape(-1, 3, 3)


#: Chebyshev-Lobatto nodes per panel of the spectral one-beat integration
CHEB_NODES = 16
#: Largest |(U, Omega)| h on a panel of width h (the Picard iteration contracts by about this factor)
CHEB_STEP = 0.25


@functools.lru_cache(maxsize=4)
def _chebyshev_matrices(K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes x_j = -cos(pi j / (K-1)) on [-1, 1], the map from nodal values to Chebyshev
    coefficients, and the integration matrix (values at the nodes of the integral from -1).
    Cached (read-only arrays): they depend on K alone."""
    out = _chebyshev_matrices_uncached(K)
    for a in out:
        a.flags.writeable = False
    return out


def _chebyshev_matrices_uncached(K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from numpy.polynomial import chebyshev as C

    x = -np.cos(np.pi * np.arange(K) / (K - 1))
    V = C.chebvander(x, K - 1)  # V[j, k] = T_k(x_j)
    to_coef = np.linalg.inv(V)
    Vint = np.column_stack([C.chebval(x, C.chebint(np.eye(K)[k], lbnd=-1.0)) for k in range(K)])
    return x, to_coef, Vint @ to_coef


class ChebyshevMotion:
    """Dense one-beat solution as piecewise Chebyshev interpolants: ``self(t)`` -> (12, n) state
    [x, R row-major] at phases ``t`` (the interface of scipy's ``OdeSolution``)."""

    def __init__(self, edges: np.ndarray, coef: np.ndarray) -> None:
        self.edges = edges  # (P + 1,) panel boundaries [rad]
        self.coef = coef    # (P, K, 12) Chebyshev coefficients per panel

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        P, K, _ = self.coef.shape
        p = np.clip(np.searchsorted(self.edges, t, side="right") - 1, 0, P - 1)
        a, b = self.edges[p], self.edges[p + 1]
        x = (2 * t - a - b) / (b - a)
        T = np.polynomial.chebyshev.chebvander(x, K - 1)  # T_0..T_{K-1} at x
        out = np.empty((t.size, 12))
        for q in np.unique(p):
            sel = p == q
            out[sel] = T[sel] @ self.coef[q]
        return out.T


def _integrate_chebyshev(velocity: "PeriodicVelocities", t_end: float, max_iter: int = 200):
    """Spectral integration of the one-beat motion from the trigonometric velocities.

    The motion g' = g [Omega, U] is linear in g: on each of P panels the fundamental solution
    from the identity is found by Picard iteration on K Chebyshev-Lobatto nodes (spectral
    collocation, every panel at once), and the panels are composed, g(t) = g(a_p) Phi_p(t).
    P is set so that the highest harmonic of the velocities spans at most half a period and
    |(U, Omega)| h <= CHEB_STEP on every panel: the interpolants are then accurate to rounding
    (1e-15 against DOP853 at 1e-13). Returns None when the iteration does not converge.
    """
    K = CHEB_NODES
    x, to_coef, Q = _chebyshev_matrices(K)
    probe = np.linspace(0.0, t_end, 8 * velocity.n_phases + 1)
    U, Om = velocity(probe)
    vmax = float(np.sqrt((U * U).sum(1) + (Om * Om).sum(1)).max())
    P = int(max(velocity.n_phases, np.ceil(t_end * vmax / CHEB_STEP), 4))
    edges = np.linspace(0.0, t_end, P + 1)
    h = edges[1] - edges[0]
    tn = (edges[:-1, None] + (x[None, :] + 1.0) * (h / 2)).ravel()  # (P K,)
    U, Om = velocity(tn)
    m = (np.hstack([U, Om]) @ _RHS_MAP.T).reshape(P, K, 3, 4)  # [U | [Omega]x] at the nodes
    Qh = Q * (h / 2)
    Z0 = np.zeros((3, 4))
    Z0[:, 1:] = np.eye(3)
    Z = np.broadcast_to(Z0, (P, K, 3, 4)).copy()
    for _ in range(max_iter):
        F = (Z[..., 1:] @ m).reshape(P, K, 12)
        Zn = (Z0.ravel() + Qh @ F).reshape(P, K, 3, 4)
        delta = float(np.abs(Zn - Z).max())
        Z = Zn
        if delta < 1e-15 * max(1.0, float(np.abs(Z[..., 0]).max())):
            break
    else:
        return None
    # compose the panels: g(t) = g(a_p) Phi_p(t)
    Rs, xs = np.eye(3), np.zeros(3)
    out = np.empty((P, K, 12))
    for q in range(P):
        Rq, xq = Z[q, :, :, 1:], Z[q, :, :, 0]
        out[q, :, :3] = xs + xq @ Rs.T
        Rg = Rs @ Rq
        out[q, :, 3:] = Rg.reshape(K, 9)
        Rs, xs = Rg[-1], out[q, -1, :3].copy()
    coef = np.einsum("kj,pjc->pkc", to_coef, out)
    return ChebyshevMotion(edges, coef), P * K


def integrate_motion(velocity: VelocityFunction, t_end: float = TWO_PI, rtol: float = RTOL,
                     atol: float = ATOL) -> Motion:
    """Integrate ``dx/dt = R U_b``, ``dR/dt = R [Omega_b]x`` from ``g(0) = identity``.

    Parameters
    ----------
    velocity : callable
        ``velocity(t) -> (U_b (3,), Omega_b (3,))`` at beat phase ``t`` [rad]; body frame.
        A :class:`PeriodicVelocities` is integrated spectrally (:class:`ChebyshevMotion`:
        piecewise Chebyshev collocation, accurate to rounding); any other function with
        DOP853.
    t_end : float
        End phase [rad] (``2*pi`` for one beat).
    rtol, atol : float
        DOP853 tolerances.

    Returns
    -------
    Motion
        Dense solution; ``motion(t) -> (x (n,3) [L], Rotation)``.
    """
    if isinstance(velocity, PeriodicVelocities):
        spectral = _integrate_chebyshev(velocity, float(t_end))
        if spectral is not None:
            return Motion(spectral[0], float(t_end), spectral[1])
    y0 = np.concatenate([np.zeros(3), np.eye(3).ravel()])
    sol = solve_ivp(_rhs(velocity), (0.0, float(t_end)), y0, method="DOP853", rtol=rtol, atol=atol,
                    dense_output=True)
    if not sol.success:
        raise RuntimeError(f"one-beat integration failed: {sol.message}")
    return Motion(sol.sol, float(t_end), int(sol.nfev))


# ---------------------------------------------------------------------------------------------
# screw decomposition
# ---------------------------------------------------------------------------------------------
def twist_angle(rot: Rotation, axis: np.ndarray) -> np.ndarray:
    """Angle [rad] of the twist of ``rot`` about the unit ``axis`` (swing-twist decomposition).

    ``rot = swing * twist`` with ``twist`` a rotation about ``axis`` and ``swing`` about an axis
    normal to it. Returned in (-2*pi, 2*pi]; equal rotations may differ by 2*pi (unwrap it).
    """
    q = rot.as_quat()  # scalar last (x, y, z, w)
    return 2.0 * np.arctan2(q[..., :3] @ axis, q[..., 3])


def continuous_roll(motion: Motion, axis: np.ndarray, n_samples: int = 4096,
                    t_end: float = TWO_PI) -> np.ndarray:
    """Roll about ``axis`` [rad] followed continuously through ``[0, t_end]`` (one beat).

    The twist angle of ``R(t)`` about the fixed lab ``axis`` is sampled densely and unwrapped,
    so a roll of more than 180 degrees per beat (which ``G`` alone cannot tell from its
    complement) is followed correctly. Returns the angle at ``n_samples`` equispaced phases,
    starting at 0.
    """
    t = np.linspace(0.0, t_end, n_samples)
    matrices = getattr(motion, "matrices", None)
    if not callable(matrices):
        phi = np.unwrap(twist_angle(motion(t)[1], axis))
        return phi - phi[0]
    # The twist from the matrix without making Rotation objects: with q = (sin(a/2) u, cos(a/2)),
    # 4 q_w q_v = vee(R - R^T) and 4 q_w^2 = 1 + tr R, so tan(twist/2) = vee(R - R^T).n / (1 + tr R)
    # (equal to twist_angle mod 2 pi).  Where 1 + tr R is small (a rotation by about pi) both
    # vanish, so there, and at the two ends whose difference is returned, the quaternion is used.
    R = matrices(t)
    vee = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=-1)
    den = 1.0 + np.trace(R, axis1=1, axis2=2)
    phi = 2.0 * np.arctan2(vee @ axis, den)
    exact = np.flatnonzero(np.abs(den) < 1e-3)
    exact = np.unique(np.concatenate([[0, t.size - 1], exact]))
    phi[exact] = twist_angle(Rotation.from_matrix(R[exact]), axis)
    phi = np.unwrap(phi)
    return phi - phi[0]


@dataclass(frozen=True)
class Screw:
    """Screw (Chasles) decomposition of the one-beat rigid motion ``G = g(2*pi)``.

    ``G(x) = p + R_G (x - p) + advance * axis`` with ``R_G`` the rotation by ``roll`` about
    ``axis``. When the swimmer does not rotate (``rotates`` False) ``G`` is a pure translation:
    ``axis`` is the direction of travel and ``point`` the origin.

    Attributes
    ----------
    axis : (3,) unit vector (lab = initial body frame)
    point : (3,) point on the screw axis closest to the origin [L]
    roll : float, roll about ``axis`` per beat [rad], followed continuously (any magnitude)
    advance : float, translation along ``axis`` per beat [L]
    rotates : bool
    R : Rotation, the rotation part of G;  x : (3,) its translation part [L]
    """

    axis: np.ndarray
    point: np.ndarray
    roll: float
    advance: float
    rotates: bool
    R: Rotation
    x: np.ndarray

    @classmethod
    def from_motion(cls, motion: Motion, n_samples: int = 4096) -> "Screw":
        """Decompose ``G = motion(2*pi)``; the roll is followed through the beat."""
        xg, Rg = motion(TWO_PI)
        xg, Rg = xg[0], Rg[0]
        rotvec = Rg.as_rotvec()
        theta = float(np.linalg.norm(rotvec))
        if theta > 1e-7:
            axis = rotvec / theta
        else:  # G's angle is ~0 (mod 2*pi): the axis is the mean angular velocity direction
            axis = _mean_rotation_axis(motion, xg)
        roll = float(continuous_roll(motion, axis, n_samples)[-1])
        rotates = abs(roll) > NO_ROTATION_RAD
        if not rotates:
            norm = np.linalg.norm(xg)
            axis = xg / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
            return cls(axis, np.zeros(3), 0.0, float(norm), False, Rg, xg)
        advance = float(xg @ axis)
        perp = xg - advance * axis
        half = 0.5 * roll
        # point on the axis: solves (I - R_G) p = perp with p . axis = 0
        s = np.sin(half)
        if abs(s) < 1e-14:  # roll a multiple of 2*pi: G is a translation, the axis is undetermined
            point = np.zeros(3)
        else:
            point = 0.5 * (perp + np.cos(half) / s * np.cross(axis, perp))
        return cls(axis, point, roll, advance, True, Rg, xg)

    def oriented(self, sign: float) -> "Screw":
        """The same screw with the axis direction multiplied by ``sign`` (+1 or -1)."""
        if sign > 0:
            return self
        return Screw(-self.axis, self.point, -self.roll, -self.advance, self.rotates, self.R, self.x)

    def flow(self, s, x: np.ndarray, roll: float | None = None) -> np.ndarray:
        """Apply the one-parameter screw ``S_s`` (``S_1`` = G) to points ``x`` (n, 3).

        ``S_s(x) = p + Rot(axis, s roll)(x - p) + s advance axis`` with ``s`` (n,) real.
        ``roll`` picks the branch (any value congruent to the roll mod 2 pi; default the
        continuous roll). For a non-rotating swimmer ``S_s(x) = x + s x_G``.
        """
        s = np.broadcast_to(np.asarray(s, float), (len(x),))
        if not self.rotates:
            return x + np.outer(s, self.x)
        roll = self.roll if roll is None else roll
        Rs = Rotation.from_rotvec(np.outer(s * roll, self.axis))
        return self.point + Rs.apply(x - self.point) + np.outer(s * self.advance, self.axis)

    def power(self, n) -> tuple[np.ndarray, Rotation]:
        """``G**n`` for integer array ``n`` (negative allowed): translations (m,3), Rotation (m)."""
        n = np.atleast_1d(np.asarray(n))
        if not self.rotates:
            return np.outer(n, self.x), Rotation.from_rotvec(np.outer(n, self.R.as_rotvec()))
        Rn = Rotation.from_rotvec(np.outer(n * self.roll, self.axis))
        xn = self.point - Rn.apply(self.point) + np.outer(n * self.advance, self.axis)
        return xn, Rn


def _mean_rotation_axis(motion: Motion, fallback: np.ndarray) -> np.ndarray:
    """Axis of the beat-averaged rotation vector increments (used when G's angle is ~0)."""
    t = np.linspace(0.0, TWO_PI, 1025)
    R = motion(t)[1]
    incr = (R[:-1].inv() * R[1:]).as_rotvec()  # body-frame increments
    lab = R[:-1].apply(incr).sum(axis=0)
    norm = np.linalg.norm(lab)
    if norm > 1e-12:
        return lab / norm
    f = np.linalg.norm(fallback)
    return fallback / f if f > 0 else np.array([0.0, 0.0, 1.0])


# ---------------------------------------------------------------------------------------------
# trajectories of any length
# ---------------------------------------------------------------------------------------------
def lift(motion: Motion, screw: Screw, t) -> tuple[np.ndarray, Rotation]:
    """``g(t)`` at any phases ``t`` [rad] from one beat and powers of ``G``.

    ``g(t + 2*pi*n) = G**n g(t)``: positions (n, 3) [L] and orientations (body -> lab).
    """
    t = np.atleast_1d(np.asarray(t, float))
    n = np.floor(t / TWO_PI).astype(int)
    tau = t - n * TWO_PI
    # tau == 2*pi from rounding: keep it inside the beat
    tau = np.clip(tau, 0.0, TWO_PI)
    x1, R1 = motion(tau)
    xn, Rn = screw.power(n)
    return xn + Rn.apply(x1), Rn * R1


def lift_positions(motion: Motion, screw: Screw, t) -> np.ndarray:
    """The positions of :func:`lift` alone (n, 3) [L], without making the orientations."""
    t = np.atleast_1d(np.asarray(t, float))
    n = np.floor(t / TWO_PI).astype(int)
    tau = np.clip(t - n * TWO_PI, 0.0, TWO_PI)
    xn, Rn = screw.power(n)
    return xn + Rn.apply(motion.positions(tau))
