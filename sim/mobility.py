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

import threading
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from .geometry import (MAX_QUAD_SPACING_EPS, CoarseQuadratureWarning, Discretisation, Head,
                       check_ownership, flagellum_cells)
from .stokeslet import nn_block
from .waveforms import Waveform, XYZWaveform

TWO_PI = 2 * np.pi

#: Phases assembled and solved together by :meth:`MobilitySolver.velocities` (the arrays of one
#: chunk stay in cache; the result does not depend on it).
PHASE_CHUNK = 2
#: Memory [bytes] for the blocks of the phases :meth:`MobilitySolver.velocities` solves together
#: (at the default resolution all 32 phases of a beat: about 45 MB).
SOLVE_BYTES = 128 * 2**20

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
    """(..., 3) vectors → (..., 3, 3) matrices with skew(v) @ w = v × w."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], axis=-2)


def _owners(force: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """Index of the nearest force point of every quadrature point (one KD-tree search)."""
    force = np.asarray(force, dtype=float).reshape(len(force), -1)
    quad = np.asarray(quad, dtype=float).reshape(len(quad), -1)
    return cKDTree(force).query(quad)[1]


class _Owned:
    """Quadrature points owned by a range of force points, sorted by owner (for ``nn_block``)."""

    def __init__(self, owner: np.ndarray, lo: int, hi: int, name: str):
        sel = np.flatnonzero((owner >= lo) & (owner < hi))
        local = owner[sel] - lo
        order = np.argsort(local, kind="stable")
        self.index = sel[order]  # quadrature indices, owner-sorted
        counts = np.bincount(local, minlength=hi - lo)
        if np.any(counts == 0):
            nu = sp.csr_matrix((np.ones(sel.size), (np.arange(sel.size), local)),
                               shape=(sel.size, hi - lo))
            check_ownership(nu, name)
        self.starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.key = owner[self.index].tobytes() + self.index.tobytes()

    def reduce(self, values: np.ndarray, axis: int = 0) -> np.ndarray:
        """Sum owner-sorted per-quadrature-point values (along ``axis``) onto their force points."""
        return np.add.reduceat(values, self.starts, axis=axis)


class _SharedCache:
    """A small least-recently-used cache shared by the solvers of a process (and its threads: a
    Dask worker runs several), for the set-up that depends on the head and discretisation only."""

    def __init__(self, size: int):
        self._items: OrderedDict = OrderedDict()
        self._size = size
        self._lock = threading.Lock()

    def get(self, key):
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key, value):
        with self._lock:
            self._items[key] = value
            while len(self._items) > self._size:
                self._items.popitem(last=False)
        return value


#: Head blocks shared between solvers (key: head semi-axes and orientation, discretisation,
#: head owners).
_HEAD_BLOCKS = _SharedCache(8)


class _HeadBlock:
    """Everything about the head rows and head-owned columns that does not change over the beat:
    the head–head block's inverse and its products with the constant rows and columns."""

    def __init__(self, xh: np.ndarray, Xq: np.ndarray, wq: np.ndarray, owned: _Owned, eps: float):
        X, w = Xq[owned.index], wq[owned.index]
        A_hh = nn_block(xh, X, w, owned.starts, eps)
        self.A_hh = A_hh
        self.inv = la.inv(A_hh, check_finite=False)
        self.W = owned.reduce(w)
        self.Y = owned.reduce(w[:, None] * X)
        self.R = _rigid_columns(xh)                      # (3Nh, 6)
        self.C = _constraint_rows(self.W, self.Y)       # (6, 3Nh)
        self.C_inv = self.C @ self.inv                   # (6, 3Nh)
        self.C_inv_R = self.C_inv @ self.R               # (6, 6)
        # single-precision copies for the approximate Schur complement (MobilitySolver)
        self.inv32 = self.inv.astype(np.float32)
        self.R32 = self.R.astype(np.float32)


def _rigid_columns(x: np.ndarray) -> np.ndarray:
    """(..., 3n, 6) columns of U and Ω in the no-slip rows of points ``x`` (..., n, 3): −U − Ω × x."""
    batch, n = x.shape[:-2], x.shape[-2]
    eye = np.broadcast_to(-np.eye(3), batch + (n, 3, 3)).reshape(batch + (3 * n, 3))
    return np.concatenate([eye, _skew(x).reshape(batch + (3 * n, 3))], axis=-1)


def _constraint_rows(W: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """(..., 6, 3n) force- and torque-free rows: Σ W_j f_j and Σ Y_j × f_j (W (..., n), Y (..., n, 3))."""
    batch, n = W.shape[:-1], W.shape[-1]
    top = (np.eye(3)[:, None, :] * W[..., None, :, None]).reshape(batch + (3, 3 * n))
    return np.concatenate([top, np.swapaxes(_skew(Y), -3, -2).reshape(batch + (3, 3 * n))], axis=-2)


#: Largest number of iterative-refinement steps of the mixed-precision solve (it needs two at
#: the default resolution: the single-precision Schur complement is accurate to about 1e-6).
MAX_REFINEMENT_STEPS = 6
#: The refinement stops when the estimated error of the solution, |dx|^2 / |dx_previous| (the
#: last correction times the observed contraction) or |dx| itself, is below this times |x|.
REFINEMENT_RTOL = 1e-15


def _schur(head: _HeadBlock, B: dict, dtype=np.float64) -> np.ndarray:
    """Schur complement (M, 3Nf + 6, 3Nf + 6) of the head block, unknowns [f_flagellum, U, Ω]:
    S = A_rr − A_rh A_hh⁻¹ A_hr.  With ``dtype=np.float32`` the coupling A_fh A_hh⁻¹ [A_hf | R_h]
    (nearly all of the cost) is multiplied in single precision: an approximation of S for
    :func:`_refined_schur_solve`; all other terms are exact."""
    M, nf, nh = B["fh"].shape
    S = np.empty((M, nf + 6, nf + 6))
    S[:, :nf, :nf] = B["ff"]
    S[:, :nf, nf:] = B["Rf"]
    if dtype == np.float64:
        P = (B["fh"].reshape(-1, nh) @ head.inv).reshape(M, nf, nh)  # A_fh A_hh⁻¹, one product
        HR = np.concatenate([B["hf"], np.broadcast_to(head.R, (M,) + head.R.shape)], axis=-1)
    else:
        P = (B["fh"].reshape(-1, nh).astype(dtype) @ head.inv32).reshape(M, nf, nh)
        HR = np.concatenate([B["hf"].astype(dtype), np.broadcast_to(head.R32, (M,) + head.R.shape)],
                            axis=-1)
    S[:, :nf] -= P @ HR
    S[:, nf:, :nf] = B["Cf"] - head.C_inv @ B["hf"]
    S[:, nf:, nf:] = -head.C_inv_R
    return S


def _head_forces(head: _HeadBlock, B: dict, x_r: np.ndarray) -> np.ndarray:
    """Head unknowns x_h = −A_hh⁻¹ (A_hf f_f + R_h (U, Ω)) (M, 3Nh) of the reduced solution x_r."""
    nf = B["ff"].shape[-1]
    z = (B["hf"] @ x_r[:, :nf, None])[..., 0] + x_r[:, nf:] @ head.R.T
    return -(z @ head.inv.T)


def _schur_residual(head: _HeadBlock, B: dict, rhs: np.ndarray, x_r: np.ndarray) -> np.ndarray:
    """rhs − S x_r with the exact (double-precision) Schur complement applied matrix-free,
    S x = A_rr x − A_rh A_hh⁻¹ A_hr x (matrix-vector products only); (M, 3Nf + 6)."""
    nf = B["ff"].shape[-1]
    xf, u = x_r[:, :nf], x_r[:, nf:]
    xh = _head_forces(head, B, x_r)
    r = rhs.copy()
    r[:, :nf] -= (B["ff"] @ xf[..., None] + B["fh"] @ xh[..., None] + B["Rf"] @ u[..., None])[..., 0]
    r[:, nf:] -= (B["Cf"] @ xf[..., None])[..., 0] + xh @ head.C.T
    return r


def _refined_schur_solve(head: _HeadBlock, B: dict, rhs: np.ndarray) -> np.ndarray | None:
    """Solve S x = rhs (M phases) by LU of the single-precision Schur complement
    (:func:`_schur` with float32) and iterative refinement against the exact S
    (:func:`_schur_residual`).  Each step multiplies the error by ‖S̃⁻¹(S − S̃)‖ (about 1e-6
    at the default resolution), so two steps reach double-precision rounding; it stops when the
    estimated error is below :data:`REFINEMENT_RTOL` ‖x‖.  Returns None when the refinement does
    not contract (the caller then uses the double-precision Schur complement)."""
    S = _schur(head, B, np.float32).astype(np.float32)  # factorised in single precision too
    try:
        lus = [la.lu_factor(S[m], check_finite=False) for m in range(len(S))]
    except (ValueError, la.LinAlgError):  # pragma: no cover - non-finite or singular
        return None

    def solve(r):  # corrections in single precision; the residuals are exact
        r32 = r.astype(np.float32)
        return np.stack([la.lu_solve(lu, r32[m], check_finite=False) for m, lu in enumerate(lus)]).astype(float)

    x = solve(rhs)
    scale = np.abs(x).max()
    prev = np.inf
    for _ in range(MAX_REFINEMENT_STEPS):
        dx = solve(_schur_residual(head, B, rhs, x))
        x += dx
        size = np.abs(dx).max()
        if not np.isfinite(size) or size > 0.5 * prev:  # not contracting
            return None
        if size <= REFINEMENT_RTOL * scale or (np.isfinite(prev) and size * size <= REFINEMENT_RTOL * scale * prev):
            return x
        prev = size
    return None


_CONTROLLER: list = []


def _blas_controller():
    """One ``ThreadpoolController`` per process (scanning the loaded libraries, which
    ``threadpool_limits`` does on every call, costs about 1 ms; a limit from the controller 10 us)."""
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0]


class _BlasOneThread:
    """Re-entrant one-thread BLAS limit: the system is too small for threaded BLAS to pay."""

    def __init__(self):
        self._depth = 0
        self._ctx = None

    def __enter__(self):
        if self._depth == 0:
            self._ctx = _blas_controller().limit(limits=1, user_api="blas")
            self._ctx.__enter__()
        self._depth += 1
        return self

    def __exit__(self, *exc):
        self._depth -= 1
        if self._depth == 0:
            self._ctx.__exit__(*exc)
            self._ctx = None
        return False


#: Head- and discretisation-dependent set-up of :class:`MobilitySolver` (surfaces, owners,
#: quadrature status), shared by the solvers of one head and discretisation: a lookup-table build
#: makes one solver per point.  Arrays are read-only.
_STATIC = _SharedCache(8)


def _static_geometry(h: Head, d: Discretisation, key: tuple) -> dict:
    """The waveform-independent geometry of a solver of head ``h`` and discretisation ``d``
    (cached under ``key``: semi-axes, orientation, discretisation)."""
    got = _STATIC.get(key)
    if got is not None:
        return got
    head_points, _ = h.surface(d.head_force_n, d.head_grid)
    head_quad, head_w = h.surface(d.head_quad_n, d.head_grid)
    s_force = d.flagellum_parameters(d.flag_force)
    s_quad = d.flagellum_parameters(d.flag_quad)
    edges = flagellum_cells(s_quad)
    out: dict = {"head_points": head_points, "head_quad": head_quad,
                 "head_weights": head_w if d.weights == "area" else np.ones_like(head_w),
                 "s_force": s_force, "s_quad": s_quad, "edges": edges,
                 "s_all": np.concatenate([s_force, s_quad, edges]), "junction": h.junction,
                 "quadrature": d.quadrature_status(h)}
    if d.assignment != "global":  # fixed owners: head in space, flagellum in its parameter
        n_head = len(head_points)
        owner = np.concatenate([_owners(head_points, head_quad),
                                n_head + _owners(s_force, s_quad)])
        fixed = (_Owned(owner, 0, n_head, "head"),
                 _Owned(owner, n_head, n_head + d.flag_force, "flagellum"))
        if np.any(fixed[1].index < len(head_quad)):  # pragma: no cover
            raise AssertionError("per-part search gave a head quadrature point to the flagellum")
        hi = fixed[0].index
        out.update(fixed_owner=owner, fixed=fixed, head_sorted=(head_quad[hi], out["head_weights"][hi]))
    for v in [*out.values(), *out.get("head_sorted", ())]:
        if isinstance(v, np.ndarray):
            v.flags.writeable = False
    return _STATIC.put(key, out)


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
        Resolution, layout and ε (default ``Discretisation()``: 136 force, 700 quadrature points).

    Notes
    -----
    Nearest-neighbour assignment (Smith 2018): with ``disc.assignment == "per-part"`` head
    quadrature points go to head force points (in space) and flagellum ones to flagellum force
    points (in the flagellum parameter), the same at every phase; with ``"global"`` one search
    over all points is made at every phase (as the NEAREST code).  With ``disc.weights ==
    "area"`` flagellum quadrature weights are the chord lengths of the quadrature cells, so a
    user waveform need not be parametrised by arclength.

    The head is rigid in the body frame, so the head–head block (head rows, columns of the head
    force points) does not change over the beat while the head's quadrature points keep their
    owners: its inverse is computed once and each phase solves only the Schur complement on the
    flagellum unknowns and (U, Ω) — a 3N_f + 6 system instead of 3N + 6.  With
    ``mixed_precision`` (the default) the complement's coupling product is formed in single
    precision and the solution refined against the exact complement to double-precision
    rounding (two steps at the default resolution; agreement with the double-precision solve
    ≤ 1e-12), falling back to the double-precision complement if the refinement does not
    contract.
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

        orient = None if h.orientation is None else tuple(h.orientation.as_quat().tolist())
        self._head_key = (h.a1, h.a2, h.a3, orient, d)
        static = _static_geometry(h, d, self._head_key)
        self.head_points, self.head_quad = static["head_points"], static["head_quad"]
        self.head_weights = static["head_weights"]
        self.s_force, self.s_quad = static["s_force"], static["s_quad"]
        self._edges, self._s_all = static["edges"], static["s_all"]
        self.junction = static["junction"]

        self.n_head = len(self.head_points)
        self.n_force = self.n_head + d.flag_force
        self.n_unknowns = 3 * self.n_force + 6
        self._global = d.assignment == "global"
        if not self._global:  # fixed owners: head in space, flagellum in its parameter
            self._fixed_owner = static["fixed_owner"]
            self._fixed = static["fixed"]
            self._head_sorted = static["head_sorted"]
        self._check_distinct_force_points()
        self._blas = _BlasOneThread()
        #: solve with the single-precision Schur complement and iterative refinement to double
        #: precision (the result agrees with the double-precision solve to ~1e-13); False: the
        #: double-precision Schur complement
        self.mixed_precision = True
        self.quadrature = dict(static["quadrature"])
        if self.quadrature["status"] != "ok":
            warnings.warn(
                f"quadrature spacing {self.quadrature['max_spacing_over_eps']:.2f} eps exceeds "
                f"{MAX_QUAD_SPACING_EPS} eps (eps = {d.eps:.4g} L, head "
                f"{self.quadrature['quad_spacing_head']:.4g} L, flagellum "
                f"{self.quadrature['quad_spacing_flagellum']:.4g} L): the result is not "
                "converged in the quadrature; use more quadrature points (head_quad_n, "
                "flag_quad) or a larger eps", CoarseQuadratureWarning, stacklevel=2)

    def _check_distinct_force_points(self) -> None:
        """Two force points in one place give two equal no-slip rows: a singular system.  It
        happens when the flagellum's first point sits on the junction (``flag_points="ends"``)
        and the head grid has a point there (odd ``head_force_n``)."""
        # the whole flagellum at phase 0, not its first point alone: a waveform that caches its
        # shape per parameter set (the kappa-model) then integrates it once for the solves too
        if isinstance(self.waveform, XYZWaveform):  # no shape cache: the one point suffices
            xf = np.asarray(self.waveform.centreline(self.s_force[:1], 0.0), float).reshape(1, 3) + self.junction
        else:
            xf = self.flagellum(0.0)["force_points"][:1]
        d = np.linalg.norm(self.head_points - xf, axis=1).min()
        if d < 1e-6 * self.disc.eps:
            raise ValueError(
                f"a head force point coincides with the flagellum's first force point at the junction "
                f"(head_force_n={self.disc.head_force_n} is odd, so the head grid has a point on the "
                f"ξ3 axis, and flag_points={self.disc.flag_points!r}): the system would be singular. "
                "Use an even head_force_n or flag_points='centres'.")

    def _split(self, owner: np.ndarray) -> tuple[_Owned, _Owned]:
        Nh, N = self.n_head, self.n_force
        return _Owned(owner, 0, Nh, "head"), _Owned(owner, Nh, N, "flagellum")

    # ------------------------------------------------------------------ assembly
    @property
    def nu(self) -> sp.csr_matrix:
        """Nearest-neighbour matrix (Q × N), quadrature points head first, in the order of
        :attr:`head_quad` and :attr:`s_quad` (for ``assignment="global"``: at phase 0)."""
        owner = self._owner(self.flagellum(0.0))
        Q = owner.size
        return sp.csr_matrix((np.ones(Q), (np.arange(Q), owner)), shape=(Q, self.n_force))

    def flagellum(self, t: float) -> dict:
        """Body-frame flagellum geometry at phase ``t``.

        Returns
        -------
        dict with ``force_points`` (Nf, 3), ``force_velocity`` (Nf, 3), ``quad_points`` (Qf, 3)
        and ``quad_weights`` (Qf,) [L, or 1 for ``weights="none"``], in the order of
        :attr:`s_force` / :attr:`s_quad` — positions include the junction.
        """
        return {k: v[0] for k, v in self.flagellum_phases(np.array([float(t)])).items()}

    def flagellum_phases(self, phases) -> dict:
        """:meth:`flagellum` at every phase of ``phases`` (M,): the same keys, each array with a
        leading phase axis (M, ...).  Uses the waveform's ``sample(s, phases)`` when it has one
        (all phases in one vectorised evaluation), else its ``centreline``/``velocity`` per phase."""
        phases = np.atleast_1d(np.asarray(phases, dtype=float))
        Nf, Qf = self.disc.flag_force, self.disc.flag_quad
        area = self.disc.weights == "area"
        # the quadrature-cell edges are only needed for chord-length weights
        s_pos = self._s_all if area else self._s_all[:Nf + Qf]
        sample = getattr(self.waveform, "sample", None)
        if callable(sample):
            pos, vel = (np.asarray(a, float) for a in sample(s_pos, phases))
        else:  # the velocity at the same parameters lets a waveform reuse its arclength inversion
            pos = np.stack([np.asarray(self.waveform.centreline(s_pos, t), float) for t in phases])
            vel = np.stack([np.asarray(self.waveform.velocity(s_pos, t), float) for t in phases])
        pos = pos + self.junction
        xf, Xq = pos[:, :Nf], pos[:, Nf:Nf + Qf]
        w = (np.linalg.norm(np.diff(pos[:, Nf + Qf:], axis=1), axis=-1) if area
             else np.ones((phases.size, Qf)))
        return {"force_points": xf, "force_velocity": vel[:, :Nf], "quad_points": Xq, "quad_weights": w}

    def _owner(self, fl: dict) -> np.ndarray:
        """Owner (force-point index, head first) of every quadrature point, head first."""
        if not self._global:
            return self._fixed_owner
        return _owners(np.vstack([self.head_points, fl["force_points"]]),
                       np.vstack([self.head_quad, fl["quad_points"]]))

    def _head_block(self, oh: _Owned, quad_points: np.ndarray, quad_weights: np.ndarray) -> _HeadBlock:
        """The constant head block of the head ownership ``oh``, cached by the head, the
        discretisation and the owners (shared by every solver of the same head: a lookup-table
        build makes one solver per point)."""
        key = (self._head_key, oh.key)
        head = _HEAD_BLOCKS.get(key)
        if head is not None:
            return head
        Xq = np.vstack([self.head_quad, quad_points])
        wq = np.concatenate([self.head_weights, quad_weights])
        head = _HeadBlock(self.head_points, Xq, wq, oh, self.disc.eps)
        return _HEAD_BLOCKS.put(key, head)

    def _blocks(self, phases: np.ndarray, fl: dict | None = None):
        """The phase-dependent blocks at ``phases`` (M,) (leading phase axis), the constant head
        block and the flagellum geometry ``fl`` (:meth:`flagellum_phases`, computed if None).
        With ``assignment="global"`` the owners change with the phase, so only one phase at a
        time is accepted."""
        fl = self.flagellum_phases(phases) if fl is None else fl
        eps = self.disc.eps
        if self._global:
            if len(phases) != 1:  # pragma: no cover - callers pass one phase
                raise ValueError("assignment='global' assembles one phase at a time")
            oh, of = self._split(self._owner({k: v[0] for k, v in fl.items()}))
            Xq = np.vstack([self.head_quad, fl["quad_points"][0]])
            wq = np.concatenate([self.head_weights, fl["quad_weights"][0]])
            Xf, wf = Xq[of.index][None], wq[of.index][None]
            Xh, wh = Xq[oh.index], wq[oh.index]
        else:  # fixed owners: the head's sorted quadrature points never change
            oh, of = self._fixed
            Xh, wh = self._head_sorted
            fi = of.index - len(self.head_quad)
            Xf, wf = fl["quad_points"][:, fi], fl["quad_weights"][:, fi]
        head = self._head_block(oh, fl["quad_points"][0], fl["quad_weights"][0])
        xf = fl["force_points"]
        M, nh, nf = len(xf), 3 * self.n_head, 3 * xf.shape[1]
        # head and flagellum rows against the flagellum's quadrature points in one block; the
        # Stokeslet blocks are assembled PHASE_CHUNK phases at a time (their temporaries stay
        # in cache) into arrays of all the phases
        to_flag = np.empty((M, nh + nf, nf))
        fh = np.empty((M, nf, nh))
        for lo in range(0, M, PHASE_CHUNK):
            sl = slice(lo, lo + PHASE_CHUNK)
            x = xf[sl]
            rows = np.concatenate([np.broadcast_to(self.head_points, (len(x),) + self.head_points.shape), x],
                                  axis=1)
            nn_block(rows, Xf[sl], wf[sl], of.starts, eps, out=to_flag[sl])
            nn_block(x, Xh, wh, oh.starts, eps, out=fh[sl])
        Wf = of.reduce(wf, axis=1)
        blocks = {
            "hf": to_flag[:, :nh],  # head rows, flagellum columns
            "fh": fh,
            "ff": to_flag[:, nh:],
            "Rf": _rigid_columns(xf),
            "Cf": _constraint_rows(Wf, of.reduce(wf[..., None] * Xf, axis=1)),
        }
        return fl, head, blocks, Wf

    def system(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The dense linear system (A, b) at phase ``t``; unknowns [f (point-major), U, Ω]."""
        fl, head, B, _ = self._blocks(np.array([float(t)]))
        B = {k: v[0] for k, v in B.items()}
        nh = 3 * self.n_head
        n = self.n_unknowns
        A = np.zeros((n, n))
        A[:nh, :nh] = head.A_hh
        A[:nh, nh:n - 6] = B["hf"]
        A[:nh, n - 6:] = head.R
        A[nh:n - 6, :nh] = B["fh"]
        A[nh:n - 6, nh:n - 6] = B["ff"]
        A[nh:n - 6, n - 6:] = B["Rf"]
        A[n - 6:, :nh] = head.C
        A[n - 6:, nh:n - 6] = B["Cf"]
        b = np.zeros(n)
        b[nh:n - 6] = fl["force_velocity"][0].ravel()
        return A, b

    # ------------------------------------------------------------------ solve
    def _solve_phases(self, phases: np.ndarray, forces: bool = False, fl: dict | None = None):
        """Solve at every phase of ``phases`` (M,) at once (per-part owners) or one by one (global).

        The head block is eliminated by its Schur complement: with r = [f_flagellum, U, Ω],
        S = A_rr − A_rh A_hh⁻¹ A_hr and b_h = 0, so S x_r = b_r and
        x_h = −A_hh⁻¹ (A_hf f_f + A_hR (U, Ω)).  Returns (x_r (M, 3Nf + 6), x_h (M, 3Nh) or
        None, flagellum geometry, head block, Wf (M, Nf)).  ``fl``: the geometry at ``phases``
        if already computed.
        """
        if self._global and len(phases) > 1:
            fl = self.flagellum_phases(phases) if fl is None else fl
            parts = [self._solve_phases(phases[i:i + 1], forces, {k: v[i:i + 1] for k, v in fl.items()})
                     for i in range(len(phases))]
            x_r = np.concatenate([p[0] for p in parts])
            x_h = np.concatenate([p[1] for p in parts]) if forces else None
            fl = {k: np.concatenate([p[2][k] for p in parts]) for k in parts[0][2]}
            return x_r, x_h, fl, None, np.concatenate([p[4] for p in parts])
        with self._blas:
            fl, head, B, Wf = self._blocks(phases, fl)
            rhs = np.zeros((len(phases), B["ff"].shape[-1] + 6))
            rhs[:, :-6] = fl["force_velocity"].reshape(len(phases), -1)
            refined = _refined_schur_solve(head, B, rhs) if self.mixed_precision else None
            if refined is None:  # double-precision Schur complement
                x_r = np.linalg.solve(_schur(head, B, np.float64), rhs[..., None])[..., 0]
            else:
                x_r = refined
            x_h = _head_forces(head, B, x_r) if forces else None
        bad = ~np.all(np.isfinite(x_r), axis=1)
        if x_h is not None:
            bad |= ~np.all(np.isfinite(x_h), axis=1)
        if bad.any():
            raise FloatingPointError(f"mobility solve at t={phases[bad].tolist()} gave non-finite values "
                                     f"({self.waveform!r}, {self.disc!r})")
        return x_r, x_h, fl, head, Wf

    def solve(self, t: float) -> BodyVelocity:
        """Solve the mobility problem at beat phase ``t`` [rad].

        Returns
        -------
        BodyVelocity
            Body-frame U [L/rad], Ω [1/rad], per-point forces on the fluid and the force points.
        """
        x_r, x_h, fl, head, Wf = self._solve_phases(np.array([float(t)]), forces=True)
        sol = np.concatenate([x_h[0], x_r[0]])
        N = self.n_force
        f = sol[:3 * N].reshape(N, 3)
        W = np.concatenate([head.W, Wf[0]])
        return BodyVelocity(t=float(t), U=sol[3 * N:3 * N + 3].copy(),
                            Omega=sol[3 * N + 3:].copy(), forces=f * W[:, None],
                            points=np.vstack([self.head_points, fl["force_points"][0]]),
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
        R = self._half_beat_symmetry()
        # a phase half a beat after one met earlier is that solution rotated (no solve)
        back = np.full(phases.size, -1)
        done: dict[int, int] = {}  # phase (mod 2π, in units of 1e-9 rad) -> first row with it
        for m, t in enumerate(phases):
            if R is not None:
                back[m] = done.get(int(round(((t - np.pi) % TWO_PI) * 1e9)), -1)
            done.setdefault(int(round((t % TWO_PI) * 1e9)), m)
        solve = np.flatnonzero(back < 0)
        # the geometry of every phase in one vectorised evaluation, then the assembly (in chunks
        # of phases) and the solves of as many phases together as SOLVE_BYTES allows
        fl = self.flagellum_phases(phases[solve])
        nh, nf = 3 * self.n_head, 3 * self.disc.flag_force
        per_phase = 8 * ((nh + nf) * nf + nf * nh) * 2  # the blocks and their single-precision products
        step = max(1, int(SOLVE_BYTES // per_phase))
        for lo in range(0, solve.size, step):
            idx = solve[lo:lo + step]
            x_r = self._solve_phases(phases[idx], fl={k: v[lo:lo + step] for k, v in fl.items()})[0]
            U[idx], Om[idx] = x_r[:, -6:-3], x_r[:, -3:]
        for m in np.flatnonzero(back >= 0).tolist():  # in order: a source row is filled first
            U[m], Om[m] = R @ U[back[m]], R @ Om[back[m]]
        return U, Om

    def _half_beat_symmetry(self) -> np.ndarray | None:
        """The waveform's half-beat rotation when the discretised head shares it (None: none)."""
        fn = getattr(self.waveform, "half_beat_symmetry", None)
        R = fn() if callable(fn) else None
        if R is None or self.head.orientation is not None:
            return None
        # the rotation must map the head's force and quadrature points onto themselves
        for pts in (self.head_points, self.head_quad):
            if cKDTree(pts).query(pts @ np.asarray(R).T)[0].max() > 1e-12 * np.abs(pts).max():
                return None
        return np.asarray(R, float)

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
    x, _ = head.surface(disc.head_force_n, disc.head_grid)
    X, w = head.surface(disc.head_quad_n, disc.head_grid)
    if disc.weights == "none":
        w = np.ones_like(w)
    part = _Owned(_owners(x, X), 0, len(x), "head")
    X, w = X[part.index], w[part.index]
    with threadpool_limits(limits=1, user_api="blas"):
        A = nn_block(x, X, w, part.starts, disc.eps)
        # rigid velocity at the force points for each of the 6 unit motions
        V = -_rigid_columns(x)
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
            "Omega_mean": np.array([Om.mean(0) for _, _, Om in runs]),
            "dU_mean": np.array([rel_mean(U, U_ref) for _, U, _ in runs]),
            "dOmega_mean": np.array([rel_mean(Om, O_ref) for _, _, Om in runs]),
            "dU_max": np.array([rel_max(U, U_ref) for _, U, _ in runs]),
            "dOmega_max": np.array([rel_max(Om, O_ref) for _, _, Om in runs])}
