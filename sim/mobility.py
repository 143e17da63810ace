"""Body-frame mobility problem of a swimming sperm: no-slip on the body, force- and torque-free.

Unknowns: force densities f_j at the N force points (3N), the body-frame velocity U (3) and angular
velocity Ω (3) of the head centre x0 = 0.  Equations (body frame, viscosity 1):

    Σ_j [Σ_{q owned by j} G_ε(x_i, X_q) w_q] f_j − U − Ω × x_i = ξ̇_i      (no slip, every i)
    Σ_j W_j f_j = 0,     Σ_j Y_j × f_j = 0                                   (force- and torque-free)

with W_j = Σ_{q∈j} w_q and Y_j = Σ_{q∈j} w_q X_q.  f is the force density the body exerts on the
fluid.  The head is rigid in the body frame, so the head–head block is built once per solver and
only the blocks involving the flagellum are rebuilt at each phase.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from .geometry import (Discretisation, Head, check_ownership, flagellum_parameters,
                       nearest_neighbour_matrix)
from .stokeslet import nn_block
from .waveforms import Waveform

__all__ = ["BodyVelocity", "MobilitySolver", "rigid_resistance", "resistance_matrix",
           "refinement_study"]


@dataclass(frozen=True)
class BodyVelocity:
    """Solution of the mobility problem at one beat phase (body frame, dimensionless).

    Attributes
    ----------
    t : float
        Beat phase [rad].
    U : (3,) array
        Velocity of the head centre [L per rad of beat phase].
    Omega : (3,) array
        Angular velocity [rad per rad of beat phase].
    forces : (N, 3) array
        Force exerted on the fluid by the patch (head area or flagellum length) owned by each force
        point, W_j f_j [viscosity·L²/rad]; head points first, then flagellum from the junction.
        Sums to zero (force-free swimmer).
    points : (N, 3) array
        The force points [L].
    force_density : (N, 3) array
        The unknowns f_j: force per unit area (head) or length (flagellum) on the fluid.
    """

    t: float
    U: np.ndarray
    Omega: np.ndarray
    forces: np.ndarray
    points: np.ndarray
    force_density: np.ndarray


def _skew(v: np.ndarray) -> np.ndarray:
    """(n, 3) vectors → (n, 3, 3) matrices with skew(v) @ w = v × w."""
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1),
                     np.stack([v[:, 2], z, -v[:, 0]], -1),
                     np.stack([-v[:, 1], v[:, 0], z], -1)], axis=1)


class _Part:
    """Force points, owner-sorted quadrature points and the reduction indices of one body part."""

    def __init__(self, force_key: np.ndarray, quad_key: np.ndarray, name: str):
        self.nu = nearest_neighbour_matrix(force_key, quad_key)
        check_ownership(self.nu, name)
        owner = self.nu.indices  # one entry per row (CSR, sorted rows)
        self.order = np.argsort(owner, kind="stable")
        self.starts = np.searchsorted(owner[self.order], np.arange(self.nu.shape[1]))
        self.n_force = self.nu.shape[1]

    def reduce(self, values: np.ndarray) -> np.ndarray:
        """Sum owner-sorted per-quadrature-point values onto their force points."""
        return np.add.reduceat(values, self.starts, axis=0)


class _BlasOneThread:
    """Re-entrant ``threadpool_limits(1)``: the system is too small for threaded BLAS to pay."""

    def __init__(self):
        self._depth = 0
        self._ctx = None

    def __enter__(self):
        if self._depth == 0:
            self._ctx = threadpool_limits(limits=1, user_api="blas")
            self._ctx.__enter__()
        self._depth += 1
        return self

    def __exit__(self, *exc):
        self._depth -= 1
        if self._depth == 0:
            self._ctx.__exit__(*exc)
            self._ctx = None
        return False


class MobilitySolver:
    """Regularized-Stokeslet mobility solver for a waveform attached to an ellipsoidal head.

    Parameters
    ----------
    waveform : Waveform
        Body-frame flagellar waveform (``sim.XYZWaveform``, ``sim.KappaWaveform`` or any object
        following ``sim.Waveform``).
    head : Head, optional
        Head geometry (default ``Head()``).
    disc : Discretisation, optional
        Resolution and ε (default ``Discretisation()``: 136 force, 700 quadrature points).

    Notes
    -----
    Nearest-neighbour assignment (Smith 2018) is made within each body part: head quadrature
    points to head force points (in space), flagellum quadrature points to flagellum force points
    (in the flagellum parameter).  It is therefore the same at every phase, which keeps the
    head–head block constant.  Flagellum quadrature weights are the chord lengths of the
    quadrature cells, so a user waveform need not be parametrised by arclength.
    """

    def __init__(self, waveform: Waveform, head: Head | None = None,
                 disc: Discretisation | None = None):
        for attr in ("centreline", "velocity"):
            if not callable(getattr(waveform, attr, None)):
                raise TypeError(f"waveform {waveform!r} lacks a callable .{attr}(s, t) "
                                "(see sim.Waveform)")
        self.waveform = waveform
        self.head = Head() if head is None else head
        self.disc = Discretisation() if disc is None else disc
        d, h = self.disc, self.head

        self.head_points, _ = h.surface(d.head_force_n)
        head_quad, head_w = h.surface(d.head_quad_n)
        self._hp = _Part(self.head_points, head_quad, "head")
        self.head_quad = head_quad[self._hp.order]
        self.head_weights = head_w[self._hp.order]

        self.s_force = flagellum_parameters(d.flag_force)
        s_quad = flagellum_parameters(d.flag_quad)
        self._fp = _Part(self.s_force, s_quad, "flagellum")
        self.s_quad = s_quad[self._fp.order]
        # quadrature-cell boundaries (for the chord-length weights), in owner order
        self._s_all = np.concatenate([self.s_force, self.s_quad, np.linspace(0, 1, d.flag_quad + 1)])
        self.junction = h.junction

        self.n_head = len(self.head_points)
        self.n_force = self.n_head + d.flag_force
        self.n_unknowns = 3 * self.n_force + 6
        self._blas = _BlasOneThread()
        self._template = self._head_system()

    # ------------------------------------------------------------------ assembly
    @property
    def nu(self) -> sp.csr_matrix:
        """Nearest-neighbour matrix (Q × N) over all points, head block first (quadrature points in
        the order of :attr:`head_quad` and :attr:`s_quad`)."""
        hp = self._hp.nu[self._hp.order]
        fp = self._fp.nu[self._fp.order]
        return sp.block_diag([hp, fp], format="csr")

    def _head_system(self) -> np.ndarray:
        """Everything in the linear system that does not change with the phase."""
        Nh = self.n_head
        A = np.zeros((self.n_unknowns, self.n_unknowns))
        with self._blas:
            A[:3 * Nh, :3 * Nh] = nn_block(self.head_points, self.head_quad, self.head_weights,
                                           self._hp.starts, self.disc.eps)
        self._set_rigid_columns(A, slice(0, Nh), self.head_points)
        self._W_head = self._hp.reduce(self.head_weights)
        Y = self._hp.reduce(self.head_weights[:, None] * self.head_quad)
        self._set_constraint_rows(A, slice(0, Nh), self._W_head, Y)
        return A

    def _set_rigid_columns(self, A, rows: slice, x: np.ndarray) -> None:
        N = self.n_force
        r = slice(3 * rows.start, 3 * rows.stop)
        A[r, 3 * N:3 * N + 3] = -np.tile(np.eye(3), (len(x), 1))
        A[r, 3 * N + 3:] = _skew(x).reshape(-1, 3)  # −Ω × x = x × Ω

    def _set_constraint_rows(self, A, cols: slice, W: np.ndarray, Y: np.ndarray) -> None:
        N = self.n_force
        c = slice(3 * cols.start, 3 * cols.stop)
        A[3 * N:3 * N + 3, c] = (np.eye(3)[:, None, :] * W[None, :, None]).reshape(3, -1)
        A[3 * N + 3:, c] = _skew(Y).transpose(1, 0, 2).reshape(3, -1)

    def flagellum(self, t: float) -> dict:
        """Body-frame flagellum geometry at phase ``t``.

        Returns
        -------
        dict with ``force_points`` (Nf, 3), ``force_velocity`` (Nf, 3), ``quad_points`` (Qf, 3)
        (owner order), ``quad_weights`` (Qf,) [L] — positions include the junction.
        """
        Nf, Qf = self.disc.flag_force, self.disc.flag_quad
        pos = self.waveform.centreline(self._s_all, t) + self.junction
        vel = self.waveform.velocity(self.s_force, t)
        xf, Xq = pos[:Nf], pos[Nf:Nf + Qf]
        chords = np.linalg.norm(np.diff(pos[Nf + Qf:], axis=0), axis=1)[self._fp.order]
        return {"force_points": xf, "force_velocity": vel, "quad_points": Xq,
                "quad_weights": chords}

    def system(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The dense linear system (A, b) at phase ``t``; unknowns [f (point-major), U, Ω]."""
        A, b, _, _ = self._assemble(float(t))
        return A, b

    def _assemble(self, t: float):
        fl = self.flagellum(t)
        xf, Xq, wq = fl["force_points"], fl["quad_points"], fl["quad_weights"]
        Nh, N, eps = self.n_head, self.n_force, self.disc.eps
        hf, ff = slice(0, 3 * Nh), slice(3 * Nh, 3 * N)
        A = self._template.copy()
        A[hf, ff] = nn_block(self.head_points, Xq, wq, self._fp.starts, eps)
        A[ff, hf] = nn_block(xf, self.head_quad, self.head_weights, self._hp.starts, eps)
        A[ff, ff] = nn_block(xf, Xq, wq, self._fp.starts, eps)
        self._set_rigid_columns(A, slice(Nh, N), xf)
        Wf = self._fp.reduce(wq)
        self._set_constraint_rows(A, slice(Nh, N), Wf, self._fp.reduce(wq[:, None] * Xq))
        b = np.zeros(self.n_unknowns)
        b[ff] = fl["force_velocity"].ravel()
        return A, b, np.vstack([self.head_points, xf]), np.concatenate([self._W_head, Wf])

    # ------------------------------------------------------------------ solve
    def solve(self, t: float) -> BodyVelocity:
        """Solve the mobility problem at beat phase ``t`` [rad].

        Returns
        -------
        BodyVelocity
            Body-frame U [L/rad], Ω [1/rad], per-point forces on the fluid and the force points.
        """
        with self._blas:
            A, b, points, W = self._assemble(float(t))
            sol = np.linalg.solve(A, b)
        if not np.all(np.isfinite(sol)):
            raise FloatingPointError(f"mobility solve at t={t} gave non-finite values "
                                     f"({self.waveform!r}, {self.disc!r})")
        N = self.n_force
        f = sol[:3 * N].reshape(N, 3)
        return BodyVelocity(t=float(t), U=sol[3 * N:3 * N + 3].copy(),
                            Omega=sol[3 * N + 3:].copy(), forces=f * W[:, None], points=points,
                            force_density=f)

    def velocities(self, phases) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame U and Ω at each phase.

        Parameters
        ----------
        phases : (M,) array
            Beat phases [rad].

        Returns
        -------
        U, Omega : (M, 3) arrays
            [L/rad] and [1/rad].
        """
        phases = np.atleast_1d(np.asarray(phases, dtype=float))
        U = np.empty((phases.size, 3))
        Om = np.empty((phases.size, 3))
        with self._blas:
            for m, t in enumerate(phases):
                bv = self.solve(t)
                U[m], Om[m] = bv.U, bv.Omega
        return U, Om

    def __repr__(self) -> str:
        return f"MobilitySolver({self.waveform!r}, {self.head!r}, {self.disc!r})"


def resistance_matrix(head: Head | None = None, disc: Discretisation | None = None) -> np.ndarray:
    """6×6 resistance matrix of the rigid head alone, from the nearest-neighbour discretisation.

    Column c is (F, T) exerted on the fluid for unit rigid velocity (U, Ω) = e_c about the head
    centre; viscosity 1.  Used to validate the discretisation against exact ellipsoid results
    (``sim.exact``).
    """
    head = Head() if head is None else head
    disc = Discretisation() if disc is None else disc
    x, _ = head.surface(disc.head_force_n)
    X, w = head.surface(disc.head_quad_n)
    part = _Part(x, X, "head")
    X, w = X[part.order], w[part.order]
    with threadpool_limits(limits=1, user_api="blas"):
        A = nn_block(x, X, w, part.starts, disc.eps)
        # rigid velocity at the force points for each of the 6 unit motions
        V = np.concatenate([np.tile(np.eye(3), (len(x), 1)), -_skew(x).reshape(-1, 3)], axis=1)
        f = la.solve(A, V, check_finite=False).reshape(len(x), 3, 6)
    W = part.reduce(w)
    Y = part.reduce(w[:, None] * X)
    F = np.einsum("j,jac->ac", W, f)
    T = np.einsum("jab,jbc->ac", _skew(Y), f)
    return np.vstack([F, T])


def rigid_resistance(U, Omega, head: Head | None = None,
                     disc: Discretisation | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque (on the fluid, about the head centre) for rigid motion of the head alone.

    Parameters
    ----------
    U : (3,) array
        Velocity [L/time].
    Omega : (3,) array
        Angular velocity [rad/time].

    Returns
    -------
    F, T : (3,) arrays
        Force [viscosity·L²/time] and torque [viscosity·L³/time].
    """
    R = resistance_matrix(head, disc)
    FT = R @ np.concatenate([np.asarray(U, float), np.asarray(Omega, float)])
    return FT[:3], FT[3:]


def refinement_study(waveform: Waveform, phases, head: Head | None = None,
                     disc: Discretisation | None = None,
                     factors=(1.0, 1.5, 2.0)) -> dict:
    """How much the body-frame velocities change when the discretisation is refined.

    Parameters
    ----------
    waveform : Waveform
    phases : (M,) array
        Beat phases [rad] at which to solve.
    head, disc : optional
        Head and base discretisation (defaults as in :class:`MobilitySolver`).
    factors : sequence of float
        Refinement factors passed to :meth:`Discretisation.refined` (ε fixed); the last is the
        reference.

    Returns
    -------
    dict
        ``factors``, ``n_force`` (per factor), ``U_mean`` and ``Omega_mean`` ((F, 3), per
        radian), and ``dU_mean``, ``dOmega_mean``, ``dU_max``, ``dOmega_max`` (F,): relative
        change from the finest of the beat-mean velocities and the worst phase-wise change
        (relative to the largest value over the phases).
    """
    disc = Discretisation() if disc is None else disc
    phases = np.atleast_1d(np.asarray(phases, dtype=float))
    runs = []
    for f in factors:
        d = disc.refined(f)
        runs.append((d, *MobilitySolver(waveform, head, d).velocities(phases)))
    U_ref, O_ref = runs[-1][1], runs[-1][2]

    def rel_mean(X, ref):
        return np.linalg.norm(X.mean(0) - ref.mean(0)) / max(np.linalg.norm(ref.mean(0)), 1e-300)

    def rel_max(X, ref):
        return np.abs(X - ref).max() / max(np.abs(ref).max(), 1e-300)

    return {"factors": list(factors), "n_force": [d.n_force for d, _, _ in runs],
            "U_mean": np.array([U.mean(0) for _, U, _ in runs]),
            "Omega_mean": np.array([O.mean(0) for _, _, O in runs]),
            "dU_mean": np.array([rel_mean(U, U_ref) for _, U, _ in runs]),
            "dOmega_mean": np.array([rel_mean(O, O_ref) for _, _, O in runs]),
            "dU_max": np.array([rel_max(U, U_ref) for _, U, _ in runs]),
            "dOmega_max": np.array([rel_max(O, O_ref) for _, _, O in runs])}
