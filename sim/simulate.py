"""One swimmer: waveform -> body-frame velocities -> one beat -> screw -> exact observables.

``simulate(waveform)`` returns a :class:`Simulation` holding one densely integrated beat and the
screw decomposition of its rigid motion; trajectories of any length, the lab-frame flagellum,
canonical track tables and the exact orientation and path observables all follow from it without further
hydrodynamic cost.

Definitions of the exact observables (dimensionless: lengths in flagellum lengths L, periods in
beats; ``g(t)`` starts from the identity, so lab = initial body frame):

* precession axis n = screw axis direction of G, oriented so that psi3 < 90 deg (if psi3 = 90,
  as for planar beats, so that psi2 < 90, then psi1 < 90); when the cell
  does not rotate (``rotates`` False) n is the direction of travel;
* psi_i = (1/2pi) int_0^2pi angle(xi_i(t), n) dt -- exact, since the angle is 2pi-periodic;
* roll_per_beat_deg = rotation about n per beat, followed continuously through the beat
  (right-handed about n; may exceed 180 deg);
* dT_rot_beats = 360 / |roll_per_beat_deg|: one orbit of the head axes about n, following the
  continuous roll;
* dT_tra_beats = 360 / |wrap(roll_per_beat_deg)| with wrap into (-180, 180]: the beat-averaged
  path (the wiggle removed) advances its azimuth about the axis by the smallest angle equivalent
  to the roll, so near a full counter-rotation per beat (alpha -> 1) the head axes orbit about
  once per beat while the head centre revolves slowly;
* gamma_deg = angle between the central axis and the precession axis as lines: both are the
  screw axis of G, so 0 exactly;
* progressive_speed = |advance along the axis per beat| [L/beat];
* helix_radius = max over the beat of the distance of the head centre from the axis (the
  transverse envelope; the distance is beat-periodic under the screw, so one beat is exact);
* average path: let S_s be the continuous screw flow about the axis with S_1 = G that turns by
  the wrapped roll per beat (the slow branch, which the head centre's revolution follows). Then
  h(t) = S_{-t/2pi} x(t) is 2pi-periodic (the head path in the frame that follows the average
  path); its beat mean h_bar traces the average path S_{t/2pi} h_bar, an exact helix.
  average_path_radius = distance of h_bar from the axis (the wiggle centre; 0 when the average
  path runs along the axis), wiggle_amplitude = max over the beat of |h(t) - h_bar| (largest
  distance of the head from the average path). A uniform helix (no beat-scale motion) has
  average_path_radius = helix_radius and no wiggle. For straight swimming (no rotation) the
  central axis is the line of travel through h_bar, and average_path_radius = 0;
* pitch = progressive_speed * dT_tra_beats [L per revolution of the head centre];
* kappa_swim and path_torsion: curvature and torsion of the average path, a helix of radius
  R = average_path_radius that turns by w = wrapped roll per beat about the axis while advancing
  v (signed, along the axis) per beat: kappa = R w^2 / (R^2 w^2 + v^2), tau = w v / (R^2 w^2 + v^2)
  (right-handed positive). Planar circular swimming (v = 0) gives 1/R and 0, straight swimming
  (no rotation) 0 and 0; both are continuous between these limits. For a path along the axis
  (R -> 0) kappa -> 0 and tau -> w / v (the turning of the degenerate helix).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from .kinematics import (ATOL, RTOL, TWO_PI, Motion, PeriodicVelocities, Screw, integrate_motion,
                         lift, lift_positions)

#: Default number of phase samples per beat (README): observables change < 1e-6 relative when M
#: doubles, and trajectories agree with the direct method to <= 1e-6 (24 suffices for 1e-5).
DEFAULT_N_PHASES = 32

#: Tolerances of the ``direct`` reference mode (a mobility solve in every integrator step).
DIRECT_RTOL, DIRECT_ATOL = 1e-11, 1e-13

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


def _panel_nodes(a: float, b: float, n_panels: int) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes/weights on [a, b] (8 nodes per panel)."""
    edges = np.linspace(a, b, n_panels + 1)
    h = np.diff(edges)[:, None] / 2
    mid = (edges[:-1] + edges[1:])[:, None] / 2
    return (mid + h * _GL_NODES).ravel(), (h * _GL_WEIGHTS).ravel()


def _axis_distance(x: np.ndarray, point: np.ndarray, axis: np.ndarray) -> np.ndarray:
    d = x - point
    return np.linalg.norm(d - np.outer(d @ axis, axis), axis=1)


def exact_observables(motion: Motion, screw: Screw, mean_velocities: tuple[np.ndarray, np.ndarray],
                      n_panels: int = 256) -> tuple[dict, Screw]:
    """Exact orientation and path observables of the screw motion (see the module docstring).

    Returns the observables dict (keys of docs/CONTRACTS.md) and the screw with its axis
    oriented so that psi3 < 90 deg.
    """
    t, w = _panel_nodes(0.0, TWO_PI, n_panels // 4)
    _, R = motion(t)
    directors = R.as_matrix()  # (n, 3, 3): columns xi_i
    xi = np.swapaxes(directors, 1, 2)  # (n, i, 3): xi_i as rows
    # angle by atan2(|xi x n|, xi . n): accurate near 0 and 180 deg, unlike arccos
    angles = np.arctan2(np.linalg.norm(np.cross(xi, screw.axis), axis=-1), xi @ screw.axis)
    psi = np.degrees(w @ angles) / TWO_PI
    # orient n so that psi3 < 90; if psi3 = 90 (planar beats) break the tie with psi2, then psi1
    flip = next((p > 90.0 for p in psi[::-1] if abs(p - 90.0) > 1e-9), False)
    if flip:
        screw = screw.oriented(-1.0)
        psi = 180.0 - psi

    # Head path over one beat, seen from the frame that follows the average path: the screw flow
    # S_s with S_1 = G but turning by the *wrapped* roll (the slow branch, the head centre's
    # revolution). h(t) = S_{-t/2pi} x(t) is 2pi-periodic; its beat mean h_bar traces the
    # average path S_{t/2pi} h_bar, a perfect helix, and |h - h_bar| is the wiggle.
    n_grid = 2 * n_panels
    tg = TWO_PI * np.arange(n_grid) / n_grid
    x_grid = motion.positions(tg)
    roll = screw.roll
    rotates = screw.rotates
    speed = abs(screw.advance)
    wrapped = math.remainder(roll, TWO_PI) if rotates else 0.0
    h = screw.flow(-tg / TWO_PI, x_grid, wrapped)
    h_bar = h.mean(axis=0)  # trapezoid rule on a periodic function: spectrally accurate
    wiggle = float(np.linalg.norm(h - h_bar, axis=1).max())
    if rotates:
        point = screw.point
        dT_rot = TWO_PI / abs(roll)
        dT_tra = TWO_PI / abs(wrapped) if abs(wrapped) > 0 else math.inf
        pitch = speed * dT_tra
    else:  # straight swimming: the central axis is the line of travel through the average path
        point = h_bar - (h_bar @ screw.axis) * screw.axis
        dT_rot = dT_tra = pitch = math.inf
    helix_radius = _refine_max(motion, point, screw.axis, tg, _axis_distance(x_grid, point, screw.axis))
    average_path_radius = float(_axis_distance(h_bar[None], point, screw.axis)[0])
    kappa, torsion = helix_curvature_torsion(average_path_radius, wrapped, screw.advance)
    gamma = 0.0
    U_mean, Om_mean = mean_velocities
    exact = {
        "psi1_deg": float(psi[0]), "psi2_deg": float(psi[1]), "psi3_deg": float(psi[2]),
        "dT_rot_beats": float(dT_rot), "dT_tra_beats": float(dT_tra),
        "gamma_deg": gamma,
        "progressive_speed": float(speed),
        "helix_radius": float(helix_radius),
        "average_path_radius": average_path_radius,
        "wiggle_amplitude": wiggle,
        "pitch": float(pitch),
        "kappa_swim": float(kappa),
        "path_torsion": float(torsion),
        "roll_per_beat_deg": float(np.degrees(roll)),
        "rotates": bool(rotates),
        "U_b_mean": [float(v) for v in U_mean],
        "Omega_b_mean": [float(v) for v in Om_mean],
        # where the axis is, for R0 = identity and x0 = 0 (the track table rotates these)
        "precession_axis": [float(v) for v in screw.axis],
        "axis_point": [float(v) for v in point],
    }
    return exact, screw


def helix_curvature_torsion(radius: float, turn: float, advance: float) -> tuple[float, float]:
    """Curvature and torsion [1/L] of the helix of ``radius`` [L] turning by ``turn`` [rad] about
    its axis while advancing ``advance`` [L] along it (per beat, or per any common unit).

    kappa = R w^2 / (R^2 w^2 + v^2), tau = w v / (R^2 w^2 + v^2); a circle (v = 0) has 1/R and 0,
    a straight line (w = 0) 0 and 0.
    """
    R, w, v = abs(float(radius)), float(turn), float(advance)
    den = R * R * w * w + v * v
    if den == 0.0:  # no advance and no radius: a point (spinning or not), no curvature defined
        return (0.0, 0.0) if w == 0.0 else (math.nan, 0.0)
    return R * w * w / den, w * v / den


def _refine_max(motion: Motion, point: np.ndarray, axis: np.ndarray, t_grid: np.ndarray,
                values: np.ndarray) -> float:
    """Refine the grid maximum of the distance from the axis by a bounded 1D search."""
    from scipy.optimize import minimize_scalar

    i = int(np.argmax(values))
    h = t_grid[1] - t_grid[0]

    def neg(tt):
        x = motion.positions([min(max(tt, 0.0), TWO_PI)])
        return -_axis_distance(x, point, axis)[0]

    # the distance is 2pi-periodic; search within one grid step either side, inside the beat
    lo, hi = t_grid[i] - h, t_grid[i] + h
    if lo < 0:
        lo, hi = 0.0, h
    res = minimize_scalar(neg, bounds=(lo, min(hi, TWO_PI)), method="bounded", options={"xatol": 1e-10})
    return float(max(values[i], -res.fun))


def _jsonable(obj) -> dict:
    if obj is None:
        return {}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        d = dataclasses.asdict(obj)
    elif hasattr(obj, "params"):
        d = obj.params()
    else:
        d = {k: v for k, v in vars(obj).items() if not k.startswith("_")}
    out = {}
    for k, v in d.items():
        if isinstance(v, (np.floating, np.integer)):
            v = v.item()
        elif isinstance(v, np.ndarray):
            v = v.tolist()
        if isinstance(v, (int, float, str, bool, list, dict, type(None))):
            out[k] = v
    return out


class Simulation:
    """One simulated swimmer: one beat of rigid motion and its screw decomposition.

    Build it with :func:`simulate` (regularized-Stokeslet solve) or
    :meth:`Simulation.from_velocities` (any body-frame velocity function).

    Attributes
    ----------
    exact : dict
        Exact observables (module docstring; keys and units as docs/CONTRACTS.md).
    screw : Screw
        Screw decomposition of the one-beat motion, axis oriented so that psi3 < 90 deg.
    motion : Motion
        Dense one-beat (``method="direct"``: several beats) integration from the identity.
    velocities : PeriodicVelocities or None
        The spectral interpolant of the M phase samples (None for ``method="direct"``).
    """

    def __init__(self, motion: Motion, velocities: PeriodicVelocities | None,
                 mean_velocities: tuple[np.ndarray, np.ndarray], waveform=None, head=None, disc=None,
                 n_phases: int | None = None, method: str = "one-beat") -> None:
        self.motion = motion
        self.velocities = velocities
        self.waveform, self.head, self.disc = waveform, head, disc
        self.n_phases = n_phases
        self.method = method
        #: the solver's quadrature status (``Discretisation.quadrature_status``), None: not known
        self.quadrature: dict | None = None
        self.exact, self.screw = exact_observables(motion, Screw.from_motion(motion), mean_velocities)

    # ---- construction ---------------------------------------------------------------------
    @classmethod
    def from_velocities(cls, velocity: Callable, n_phases: int | None = DEFAULT_N_PHASES,
                        method: str = "one-beat", direct_beats: int = 3, waveform=None, head=None,
                        disc=None) -> "Simulation":
        """Simulation from a body-frame velocity function.

        Parameters
        ----------
        velocity : callable
            ``velocity(phases (M,)) -> (U (M,3), Omega (M,3))``, body frame, per radian of phase
            (the signature of ``MobilitySolver.velocities``); 2*pi-periodic.
        n_phases : int
            ``M`` phase samples per beat for the spectral interpolant (one-beat method).
        method : {"one-beat", "direct"}
            ``"direct"`` calls ``velocity`` at every integrator step over ``direct_beats`` beats
            (tolerances ``DIRECT_RTOL``/``DIRECT_ATOL``) -- the reference the one-beat method is
            tested against.
        """
        if method == "one-beat":
            M = int(n_phases or DEFAULT_N_PHASES)
            phases = TWO_PI * np.arange(M) / M
            U, Om = velocity(phases)
            interp = PeriodicVelocities(U, Om)
            motion = integrate_motion(interp, TWO_PI, RTOL, ATOL)
            return cls(motion, interp, interp.mean, waveform, head, disc, M, method)
        if method == "direct":
            def one(t):
                U, Om = velocity(np.array([t]))
                return np.asarray(U, float).reshape(3), np.asarray(Om, float).reshape(3)

            motion = integrate_motion(one, TWO_PI * int(direct_beats), DIRECT_RTOL, DIRECT_ATOL)
            # beat-mean velocities by the trapezoid rule on 64 phases (spectrally accurate)
            U, Om = velocity(TWO_PI * np.arange(64) / 64)
            mean = (np.asarray(U).mean(axis=0), np.asarray(Om).mean(axis=0))
            return cls(motion, None, mean, waveform, head, disc, None, method)
        raise ValueError(f"method must be 'one-beat' or 'direct', got {method!r}")

    # ---- trajectories -----------------------------------------------------------------------
    def trajectory(self, t) -> tuple[np.ndarray, Rotation]:
        """Head centre positions (n, 3) [L] and orientations (body -> lab) at phases ``t`` [rad].

        Starts from the identity at t = 0; any t (negative too) via ``g(t + 2 pi n) = G^n g(t)``.
        In ``direct`` mode the directly integrated solution is used where it exists.
        """
        t = np.atleast_1d(np.asarray(t, float))
        x, R = lift(self.motion, self.screw, t)
        if self.method == "direct":
            inside = (t >= 0) & (t <= self.motion.t_end)
            if inside.any():
                xd, Rd = self.motion(t[inside])
                x[inside] = xd
                q = R.as_quat()
                q[inside] = Rd.as_quat()
                R = Rotation.from_quat(q)
        return x, R

    def positions(self, t) -> np.ndarray:
        """Head centre positions (n, 3) [L] at phases ``t`` [rad]: those of :meth:`trajectory`
        without the orientations (cheaper; the same numbers)."""
        t = np.atleast_1d(np.asarray(t, float))
        if self.method == "direct" or not isinstance(self.motion, Motion):
            return self.trajectory(t)[0]
        return lift_positions(self.motion, self.screw, t)

    def centreline(self, t, n_points: int = 50) -> np.ndarray:
        """Lab-frame flagellum centreline (n, n_points, 3) [L] at phases ``t`` [rad]."""
        if self.waveform is None:
            raise ValueError("this simulation has no waveform (built from a velocity function)")
        t = np.atleast_1d(np.asarray(t, float))
        s = np.linspace(0.0, 1.0, n_points)
        junction = np.asarray(getattr(self.head, "junction", (0.0, 0.0, 2.0 / 45)), float)
        x, R = self.trajectory(t)
        out = np.empty((len(t), n_points, 3))
        for i, ti in enumerate(t):
            body = np.asarray(self.waveform.centreline(s, ti % TWO_PI), float)
            body = body + junction
            out[i] = x[i] + R[i].apply(body)
        return out

    # ---- metadata and tables --------------------------------------------------------------
    def metadata(self) -> dict:
        """JSON-able description: model, waveform parameters, head, discretisation, exact values."""
        params = _jsonable(self.waveform)
        return {
            "model": getattr(self.waveform, "name", None) if self.waveform is not None else "velocity-function",
            "params": params,
            "head": _jsonable(self.head),
            "discretisation": _jsonable(self.disc),
            # "ok" or "coarse": is the quadrature spacing fine enough for eps (sim.Discretisation)
            "quadrature": (self.quadrature if self.quadrature is not None
                           else self.disc.quadrature_status(self.head)
                           if hasattr(self.disc, "quadrature_status") else None),
            # the kappa-model is parametrised by arclength by construction
            "length_convention": params.get("length_convention",
                                            "arclength" if params.get("model") == "kappa" else None),
            "n_phases": self.n_phases,
            "method": self.method,
            "exact": dict(self.exact),
        }

    def track_table(self, beats: float | None = None, samples_per_beat: float | None = None, *,
                    fps: float | None = None, duration_s: float | None = None,
                    length_um: float | None = None, beat_hz: float | None = None,
                    track_id: str = "sim", R0: Rotation | None = None, x0=None,
                    noise_pos: float = 0.0, noise_orient_deg: float = 0.0,
                    seed: int | None = None) -> tuple[pd.DataFrame, dict]:
        """Canonical track table of this swimmer (see :func:`sim.tracks.track_table`)."""
        from .tracks import track_table

        return track_table(self, beats=beats, samples_per_beat=samples_per_beat, fps=fps,
                           duration_s=duration_s, length_um=length_um, beat_hz=beat_hz,
                           track_id=track_id, R0=R0, x0=x0, noise_pos=noise_pos,
                           noise_orient_deg=noise_orient_deg, seed=seed)


def simulate(waveform, head=None, disc=None, n_phases: int | None = None, method: str = "one-beat",
             direct_beats: int = 3, solver=None) -> Simulation:
    """Simulate one free swimmer with the regularized-Stokeslet mobility solver.

    Parameters
    ----------
    waveform : waveform protocol object (e.g. ``sim.XYZWaveform``, ``sim.KappaWaveform``)
    head, disc : ``sim.Head``, ``sim.Discretisation`` or None (defaults: human head, 136 force / 700 quadrature points)
    n_phases : int, optional
        Phase samples per beat ``M`` (default :data:`DEFAULT_N_PHASES`, set by the M-doubling
        convergence test).
    method : {"one-beat", "direct"}
        ``"one-beat"``: M mobility solves, spectral interpolation, one beat + powers of G.
        ``"direct"``: a mobility solve at every integrator step over ``direct_beats`` beats
        (reference; ~100x slower).
    solver : MobilitySolver, optional
        A prebuilt solver for this waveform (its head-head block is reused).

    Returns
    -------
    Simulation
    """
    if solver is None:
        from . import MobilitySolver

        solver = MobilitySolver(waveform, head=head, disc=disc)
    head = head if head is not None else getattr(solver, "head", None)
    disc = disc if disc is not None else getattr(solver, "disc", None)
    res = Simulation.from_velocities(solver.velocities, n_phases=n_phases, method=method,
                                     direct_beats=direct_beats, waveform=waveform, head=head,
                                     disc=disc)
    if disc is getattr(solver, "disc", None) and head is getattr(solver, "head", None):
        res.quadrature = getattr(solver, "quadrature", None)
    return res
