"""Body-frame flagellar waveforms: the xyz-model, the κ-model and the user protocol.

Everything is dimensionless: flagellum length 1, beat phase ``t`` in radians (one beat = 2π).

Conventions shared by every waveform
------------------------------------
* ``s`` is the flagellum parameter in [0, 1], with ``s = 0`` at the head junction.  For the
  built-in models it is the arclength (except for ``XYZWaveform(length_convention="zeta")``,
  where it is the axial coordinate ζ, see there).
* ``centreline(s, t)`` returns body-frame positions **relative to the junction**: the simulator
  adds the junction point ξ = (0, 0, a3) of the head.  The flagellum leaves the junction along
  +ξ3.
* ``velocity(s, t)`` returns the material velocity ∂/∂t at fixed ``s`` (body frame, length per
  unit beat phase).
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["Waveform", "XYZWaveform", "KappaWaveform"]


@runtime_checkable
class Waveform(Protocol):
    """What the simulator needs from a flagellar waveform (any object with these is simulable).

    Attributes
    ----------
    name : str
        Short model name, recorded in simulation metadata.

    Notes
    -----
    Optional: ``sample(s, phases) -> (positions (M, P, 3), velocities (M, P, 3))``, the
    centreline and velocity at every phase at once (the built-in models have it);
    ``sim.MobilitySolver`` then evaluates a beat's geometry in one call instead of one per phase.
    """

    name: str

    def centreline(self, s: np.ndarray, t: float) -> np.ndarray:
        """Body-frame centreline points relative to the junction.

        Parameters
        ----------
        s : (P,) array
            Flagellum parameter in [0, 1] (arclength for inextensible waveforms), 0 at the junction.
        t : float
            Beat phase [rad].

        Returns
        -------
        (P, 3) array
            Positions [flagellum lengths], body frame, relative to the junction (0, 0, a3).
        """
        ...

    def velocity(self, s: np.ndarray, t: float) -> np.ndarray:
        """Material velocity ∂ξ/∂t at fixed ``s``, (P, 3) [lengths per radian of beat phase]."""
        ...

    def params(self) -> dict:
        """JSON-able dict of the waveform parameters (model name included)."""
        ...


def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w  # nodes and weights on [0, 1]


class XYZWaveform:
    """The xyz-model travelling wave (Ren & Bloomfield-Gadêlha).

    ξ1 = A(ζ)[cos(kζ − t) + B], ξ2 = −α A(ζ) sin(kζ − t), ξ3 − a3 = ζ, A(ζ) = amplitude·ζ.

    Parameters
    ----------
    k : float
        Wavenumber [rad per flagellum length]; the paper uses π, 2π, 3π.
    B : float
        One-sided shift asymmetry (0: symmetric beat).
    alpha : float
        Out-of-plane amplitude ratio (0: planar beat in the ξ1–ξ3 plane, 1: circular cross-section).
    amplitude : float
        Slope of the linear amplitude envelope A(ζ) = amplitude·ζ (0.2 in the paper).
    length_convention : {"arclength", "zeta"}
        ``"arclength"`` (default): at every phase the curve is cut at unit arclength, ``s`` is
        arclength, and the material velocity at fixed ``s`` includes the motion of ζ(s, t) (the
        cut point moves along the curve as it bends).  ``"zeta"``: the curve is ζ ∈ [0, 1],
        ``s`` is ζ itself (points uniform in ζ), velocities are ∂/∂t at fixed ζ and the
        flagellum is longer than 1 when it bends.

    Notes
    -----
    In the arclength convention ζ(s, t) solves σ(ζ, t) = s with σ(ζ, t) = ∫₀^ζ |∂r/∂ζ'| dζ'
    (Gauss–Legendre quadrature, Newton iteration to 1e-14).  Differentiating σ(ζ(s,t), t) = s
    at fixed s gives ∂ζ/∂t = −(∂σ/∂t)/|∂r/∂ζ|, with ∂σ/∂t = ∫₀^ζ (r_ζ · r_ζt)/|r_ζ| dζ', so the
    material velocity r_t + r_ζ ∂ζ/∂t is exact to quadrature accuracy (no finite differences).
    """

    name = "xyz"

    def __init__(self, k: float = 2 * np.pi, B: float = 0.0, alpha: float = 0.0,
                 amplitude: float = 0.2, length_convention: str = "arclength"):
        if length_convention not in ("arclength", "zeta"):
            raise ValueError(f"length_convention must be 'arclength' or 'zeta', got {length_convention!r}")
        self.k = float(k)
        self.B = float(B)
        self.alpha = float(alpha)
        self.amplitude = float(amplitude)
        self.length_convention = length_convention
        # Composite Gauss–Legendre on panels of [0, 1] in ζ: 10 nodes on panels a fraction of a
        # wavelength wide integrate |r_ζ| (smooth, oscillating with k) to ~machine precision.
        self._panels = max(16, int(np.ceil(4 * abs(self.k))))
        self._gl = _gauss_legendre(10)
        self._last_zeta: tuple[tuple[bytes, float], np.ndarray] | None = None

    def params(self) -> dict:
        return {"model": self.name, "k": self.k, "B": self.B, "alpha": self.alpha,
                "amplitude": self.amplitude, "length_convention": self.length_convention}

    def __repr__(self) -> str:
        return (f"XYZWaveform(k={self.k:.6g}, B={self.B:.6g}, alpha={self.alpha:.6g}, "
                f"amplitude={self.amplitude:.6g}, length_convention={self.length_convention!r})")

    def half_beat_symmetry(self) -> np.ndarray | None:
        """Rotation R with shape(t + π) = R shape(t), if any: for B = 0 the rotation by π about
        ξ3 (the body velocities then obey U(t + π) = R U(t), Ω(t + π) = R Ω(t)); else None."""
        return np.diag([-1.0, -1.0, 1.0]) if self.B == 0.0 else None

    # --- the curve as a function of the axial coordinate ζ -----------------------------------
    def _r(self, z, t):
        phi = self.k * z - t
        A = self.amplitude * z
        return np.stack([A * (np.cos(phi) + self.B), -self.alpha * A * np.sin(phi), z], axis=-1)

    def _r_t(self, z, t):
        phi = self.k * z - t
        A = self.amplitude * z
        return np.stack([A * np.sin(phi), self.alpha * A * np.cos(phi), np.zeros_like(z)], axis=-1)

    def _r_z(self, z, t):
        phi = self.k * z - t
        a, k = self.amplitude, self.k
        c, s = np.cos(phi), np.sin(phi)
        return np.stack([a * (c + self.B) - a * z * k * s,
                         -self.alpha * (a * s + a * z * k * c),
                         np.ones_like(z)], axis=-1)

    def _speed(self, z, t):
        """|∂r/∂ζ| (hot path of the arclength inversion: written out, no stacking)."""
        phi = self.k * z - t
        a, k = self.amplitude, self.k
        c, s = np.cos(phi), np.sin(phi)
        d1 = a * (c + self.B - z * k * s)
        d2 = self.alpha * a * (s + z * k * c)
        return np.sqrt(d1 * d1 + d2 * d2 + 1.0)

    def _dspeed_dt(self, z, t):
        """∂|r_ζ|/∂t = (r_ζ · r_ζt)/|r_ζ| written out: with e = a(sin φ + ζk cos φ) and
        f = a(cos φ − ζk sin φ), r_ζ = (f + aB, −αe, 1) and r_ζt = (e, αf, 0)."""
        phi = self.k * z - t
        a, k = self.amplitude, self.k
        c, s = np.cos(phi), np.sin(phi)
        zk = z * k
        e = a * (s + zk * c)
        f = a * (c - zk * s)
        d1 = f + a * self.B
        ae = self.alpha * e
        return e * (d1 - self.alpha * self.alpha * f) / np.sqrt(d1 * d1 + ae * ae + 1.0)

    def _integral(self, f, z, t, table=None):
        """∫₀^z f(z', t) dz' for each z ≥ 0 (composite Gauss–Legendre, vectorised).

        ``z`` is (M, P) and ``t`` (M,): one row of ζ values per phase. ``table`` is the
        cumulative integral at the panel edges (from :meth:`_panel_table`), (M, panels + 1)."""
        x, w = self._gl
        h = 1.0 / self._panels
        if table is None:
            table = self._panel_table(f, t)
        i = np.minimum((z / h).astype(int), self._panels - 1)
        lo = i * h
        width = z - lo
        nodes = lo[..., None] + width[..., None] * x
        return np.take_along_axis(table, i, axis=1) + width * (f(nodes, t[:, None, None]) @ w)

    def _panel_table(self, f, t):
        """Cumulative ∫₀ f dζ at the panel edges, (M, panels + 1) for phases ``t`` (M,)."""
        x, w = self._gl
        h = 1.0 / self._panels
        nodes = (np.arange(self._panels)[:, None] + x[None, :]) * h
        vals = f(np.broadcast_to(nodes, (t.size,) + nodes.shape), t[:, None, None]) @ w
        table = np.zeros((t.size, self._panels + 1))
        np.cumsum(h * vals, axis=1, out=table[:, 1:])
        return table

    def arclength(self, zeta: np.ndarray, t: float) -> np.ndarray:
        """Arclength σ(ζ, t) from the junction to axial coordinate ``zeta`` ∈ [0, 1], in units of L."""
        zeta = np.asarray(zeta, dtype=float)
        return self._integral(self._speed, zeta.reshape(1, -1), np.array([float(t)]))[0].reshape(zeta.shape)

    def _zeta(self, s: np.ndarray, phases: np.ndarray) -> np.ndarray:
        """ζ(s, t) for 1-D ``s`` (P,) at ``phases`` (M,): (M, P), Newton to 1e-14."""
        if s.size and (s.min() < 0.0 or s.max() > 1.0):
            raise ValueError(f"{self!r}: flagellum parameter s must lie in [0, 1] "
                             f"(got {s.min():.6g} .. {s.max():.6g})")
        if self.length_convention == "zeta":
            return np.broadcast_to(s, (phases.size, s.size)).copy()
        table = self._panel_table(self._speed, phases)
        tt = phases[:, None]
        z = self._zeta_guess(s, phases, table)
        for _ in range(30):
            dz = (self._integral(self._speed, z, phases, table) - s) / self._speed(z, tt)
            z = np.clip(z - dz, 0.0, 1.0)
            # quadratic convergence: after a correction below 1e-9 the error is ~C 1e-18
            # (C = |sigma''| / (2 sigma') = O(k^2 amplitude)), far below 1e-14
            if np.max(np.abs(dz), initial=0.0) < 1e-9:
                break
        else:  # pragma: no cover - Newton on a smooth increasing function converges here
            raise RuntimeError(f"{self!r}: arclength inversion did not converge at t={phases}")
        return z

    def _zeta_guess(self, s: np.ndarray, phases: np.ndarray, table: np.ndarray) -> np.ndarray:
        """Starting point of the Newton iteration for ζ(s, t): the cubic Hermite interpolant of
        the inverse ζ(σ) between the panel edges, where σ (``table``) and dζ/dσ = 1/|r_ζ| are
        known (error O(h⁴) instead of the O(h²) of linear interpolation: one Newton step fewer)."""
        M, n = phases.size, self._panels
        if not s.size:
            return np.zeros((M, 0))
        edges = np.linspace(0.0, 1.0, n + 1)
        slope = 1.0 / self._speed(np.broadcast_to(edges, (M, n + 1)), phases[:, None])  # dζ/dσ
        # σ ≥ ζ, so ζ(s ≤ 1) ≤ 1 lies inside the table
        i = np.stack([np.searchsorted(row, s, side="right") - 1 for row in table]).clip(0, n - 1)
        s0, s1 = np.take_along_axis(table, i, 1), np.take_along_axis(table, i + 1, 1)
        h = s1 - s0
        u = (s[None, :] - s0) / h
        h00, h10, h01, h11 = (2 * u - 3) * u * u + 1, ((u - 2) * u + 1) * u, (3 - 2 * u) * u * u, (u - 1) * u * u
        z = (h00 * edges[i] + h10 * h * np.take_along_axis(slope, i, 1) + h01 * edges[i + 1]
             + h11 * h * np.take_along_axis(slope, i + 1, 1))
        return np.clip(z, 0.0, 1.0)

    def zeta_of_s(self, s: np.ndarray, t: float) -> np.ndarray:
        """Axial coordinate ζ(s, t) of the point at arclength ``s`` (Newton, tolerance 1e-14).

        In the ``"zeta"`` convention this is ``s`` itself."""
        s = np.asarray(s, dtype=float)
        key = (s.tobytes(), float(t))
        if self._last_zeta is not None and self._last_zeta[0] == key:
            return self._last_zeta[1].copy()
        z = self._zeta(s.ravel(), np.array([float(t)]))[0].reshape(s.shape)
        self._last_zeta = (key, z)  # centreline and velocity at the same (s, t) share it
        return z.copy()

    def _velocity_at(self, z: np.ndarray, phases: np.ndarray) -> np.ndarray:
        """Material velocity at fixed s of the points at ζ = ``z`` (M, P), phases (M,)."""
        tt = phases[:, None]
        v = self._r_t(z, tt)
        if self.length_convention == "arclength":
            sigma_t = self._integral(self._dspeed_dt, z, phases)
            z_t = -sigma_t / self._speed(z, tt)
            v = v + self._r_z(z, tt) * z_t[..., None]
        return v

    def sample(self, s: np.ndarray, phases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centreline and material velocity at many phases at once.

        Parameters
        ----------
        s : (P,) array
            Flagellum parameters in [0, 1].
        phases : (M,) array
            Beat phases [rad].

        Returns
        -------
        positions, velocities : (M, P, 3) arrays
            As :meth:`centreline` [L] and :meth:`velocity` [L/rad] at each phase.
        """
        s = np.asarray(s, dtype=float).ravel()
        phases = np.atleast_1d(np.asarray(phases, dtype=float))
        z = self._zeta(s, phases)
        return self._r(z, phases[:, None]), self._velocity_at(z, phases)

    def centreline(self, s: np.ndarray, t: float) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        return self._r(self.zeta_of_s(s, t), t)

    def velocity(self, s: np.ndarray, t: float) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        z = self.zeta_of_s(s, t)
        return self._velocity_at(z.reshape(1, -1), np.array([float(t)]))[0].reshape(z.shape + (3,))


#: Chebyshev-Lobatto nodes per panel of the spectral Frenet–Serret integration
FRENET_NODES = 16


def _frenet_spectral(kappa0: float, A: float, k: float, tau: float, s: np.ndarray,
                     phases: np.ndarray, max_iter: int = 60) -> np.ndarray | None:
    """Centreline of the κ-model at arclengths ``s`` (P,) and ``phases`` (M,): (M, P, 3).

    Integrates, in the frame turned back by the torsion angle (see :meth:`KappaWaveform.integrate`),
    F' = Ω(s) F with F = [T; U; V] and Ω = [[0, κc, κs], [−κc, 0, 0], [−κs, 0, 0]] (c, s =
    cos, sin τs), from F(0) = [e3; e1; e2], and ξ' = T.  On each of the panels of [0, 1] the
    fundamental solution from the identity is found at K Chebyshev-Lobatto nodes by Picard
    iteration (all panels and phases at once; for a linear equation the error after m sweeps
    falls like (|Ω| h)^m / m!), the panels are composed, and the positions are Chebyshev
    interpolants on each panel.  Panels are narrow enough that the fastest oscillation,
    |τ| + |k| + max κ, turns by at most 2 rad across one, and max κ · h ≤ 0.5: the interpolants
    are then accurate to rounding (1e-13 against DOP853 at rtol 1e-13).  Returns None if the
    iteration does not converge.
    """
    from .kinematics import _chebyshev_matrices

    K = FRENET_NODES
    x, to_coef, Q = _chebyshev_matrices(K)
    kmax = abs(kappa0) + abs(A)
    n_pan = int(max(2, np.ceil((abs(tau) + abs(k) + kmax) / 2.0), np.ceil(kmax / 0.5)))
    h = 1.0 / n_pan
    a = np.arange(n_pan) * h
    sn = a[:, None] + (x[None, :] + 1.0) * (h / 2)  # (n_pan, K) nodes
    M = phases.size
    kap = kappa0 + A * np.cos(k * sn[:, :, None] - phases[None, None, :])  # (n_pan, K, M)
    kc = (kap * np.cos(tau * sn)[:, :, None])[..., None]
    ks = (kap * np.sin(tau * sn)[:, :, None])[..., None]
    Qh = Q * (h / 2)
    eye = np.eye(3)
    Phi = np.broadcast_to(eye, (n_pan, K, M, 3, 3)).copy()
    W = np.empty_like(Phi)
    for _ in range(max_iter):
        # W = Ω Φ, row by row
        np.multiply(kc, Phi[..., 1, :], out=W[..., 0, :])
        W[..., 0, :] += ks * Phi[..., 2, :]
        np.multiply(-kc, Phi[..., 0, :], out=W[..., 1, :])
        np.multiply(-ks, Phi[..., 0, :], out=W[..., 2, :])
        new = (Qh @ W.reshape(n_pan, K, -1)).reshape(Phi.shape)
        new += eye
        delta = float(np.abs(new - Phi).max())
        Phi = new
        if delta < 1e-15:
            break
    else:
        return None
    # compose the panels: F(s) = Φ_p(s) F(a_p); the positions integrate T = F[0]
    F = np.broadcast_to(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), (M, 3, 3))
    xa = np.zeros((M, 3))
    coef = np.empty((n_pan, K, M, 3))
    for p in range(n_pan):
        T = (Phi[p, :, :, :1, :] @ F)[..., 0, :]  # (K, M, 3): row 0 of Φ_p F
        xs = xa + np.einsum("jk,kmc->jmc", Qh, T)  # (K, M, 3)
        coef[p] = np.einsum("kj,jmc->kmc", to_coef, xs)
        F = Phi[p, -1] @ F
        xa = xs[-1]
    # Chebyshev interpolation at the requested arclengths
    pan = np.clip((s / h).astype(int), 0, n_pan - 1)
    u = (2.0 * (s - a[pan]) / h) - 1.0
    Tk = np.polynomial.chebyshev.chebvander(u, K - 1)  # T_0..T_{K-1} at u
    out = np.empty((s.size, M, 3))
    for p in np.unique(pan):
        sel = pan == p
        out[sel] = np.einsum("ik,kmc->imc", Tk[sel], coef[p])
    out[s == 0.0] = 0.0  # the junction exactly (the interpolant gives it to rounding)
    return out.transpose(1, 0, 2)


class KappaWaveform:
    """The κ-model: curvature-driven wave integrated with the Frenet–Serret equations.

    κ(s, t) = κ0 + A_κ cos(k s − t), constant torsion τ, s ∈ [0, 1] arclength.
    ξ' = T, T' = κN, N' = −κT + τB, B' = −τN from the junction with T(0) = +e3, N(0) = e1,
    B(0) = T(0) × N(0) = e2.

    Parameters
    ----------
    kappa0 : float
        Static curvature bias [1/L] (0 … 0.6 in the paper; 0 is symmetric).
    tau : float
        Torsion [1/L] (0 is planar, in the ξ1–ξ3 plane).
    k : float
        Wavenumber [rad/L], default 2π.
    A_kappa : float
        Curvature amplitude [1/L], default 1.
    n_phases : int
        Number of beat phases at which the shape is integrated (once, at first use for a set of
        ``s``) and from which positions and velocities at any phase follow by trigonometric
        (spectral) interpolation and differentiation.  The shape's t-harmonics decay
        geometrically; 64 gives ~1e-12 agreement with direct integration.
    rtol, atol : float
        Tolerances of the DOP853 Frenet–Serret integration.

    Notes
    -----
    Parameters are fixed at construction (the phase samples are cached per set of ``s``).
    This is a small-amplitude beat (tangent angle up to ~18°) that swims about ten times slower
    than the xyz-model.
    """

    name = "kappa"

    def __init__(self, kappa0: float = 0.0, tau: float = 0.0, k: float = 2 * np.pi,
                 A_kappa: float = 1.0, n_phases: int = 64, rtol: float = 1e-12, atol: float = 1e-13):
        if n_phases < 4 or n_phases % 2:
            raise ValueError(f"n_phases must be an even integer >= 4, got {n_phases}")
        self.kappa0 = float(kappa0)
        self.tau = float(tau)
        self.k = float(k)
        self.A_kappa = float(A_kappa)
        self.n_phases = int(n_phases)
        self.rtol, self.atol = float(rtol), float(atol)
        self._cache: OrderedDict[bytes, np.ndarray] = OrderedDict()

    def params(self) -> dict:
        return {"model": self.name, "kappa0": self.kappa0, "tau": self.tau, "k": self.k,
                "A_kappa": self.A_kappa, "n_phases": self.n_phases}

    def __repr__(self) -> str:
        return (f"KappaWaveform(kappa0={self.kappa0:.6g}, tau={self.tau:.6g}, k={self.k:.6g}, "
                f"A_kappa={self.A_kappa:.6g})")

    def curvature(self, s: np.ndarray, t) -> np.ndarray:
        """κ(s, t) [1/L]; broadcasts ``s`` against ``t``."""
        return self.kappa0 + self.A_kappa * np.cos(self.k * np.asarray(s) - np.asarray(t))

    def integrate(self, s: np.ndarray, t, method: str = "spectral") -> np.ndarray:
        """Direct Frenet–Serret integration at phases ``t`` (scalar or (M,) array).

        Parameters
        ----------
        s : (P,) array
            Arclengths in [0, 1].
        t : float or (M,) array
            Beat phases [rad].
        method : {"spectral", "dop853"}
            ``"spectral"`` (default): Chebyshev collocation with Picard iteration on panels of
            s, accurate to rounding (:func:`_frenet_spectral`); ``"dop853"``: scipy's DOP853 at
            this waveform's ``rtol``/``atol`` (the reference; also used should the spectral
            iteration not converge).

        Returns
        -------
        (P, 3) array for scalar ``t``, (M, P, 3) for an array: positions relative to the junction.
        """
        s = np.asarray(s, dtype=float)
        if s.ndim != 1 or np.any(s < 0) or np.any(s > 1):
            raise ValueError("s must be a 1-D array of arclengths in [0, 1]")
        if method not in ("spectral", "dop853"):
            raise ValueError(f"method must be 'spectral' or 'dop853', got {method!r}")
        scalar = np.ndim(t) == 0
        phases = np.atleast_1d(np.asarray(t, dtype=float))
        M = phases.size
        if method == "spectral":
            pos = _frenet_spectral(self.kappa0, self.A_kappa, self.k, self.tau, s, phases)
            if pos is not None:
                return pos[0] if scalar else pos
        y0 = np.tile(np.array([0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 1, 0], dtype=float), M)
        tau = self.tau

        k, kappa0, A = self.k, self.kappa0, self.A_kappa
        out = np.empty((M, 4, 3))

        # The normal and binormal turned back by the torsion angle, U = cos(τs) N − sin(τs) B
        # and V = sin(τs) N + cos(τs) B, obey U' = −κ cos(τs) T, V' = −κ sin(τs) T and
        # T' = κ N = κ (cos(τs) U + sin(τs) V): the fast rotation at the rate τ about T is taken
        # out of the integration (its rate is κ, not sqrt(κ² + τ²)), so strongly twisted
        # waveforms take no more steps than planar ones.  U(0) = N(0), V(0) = B(0).
        def rhs(si, y):  # the hot loop of the integration: few temporaries
            Y = y.reshape(M, 4, 3)
            kap = (kappa0 + A * np.cos(k * si - phases))[:, None]
            kc, ks = kap * np.cos(tau * si), kap * np.sin(tau * si)
            T, U, V = Y[:, 1], Y[:, 2], Y[:, 3]
            out[:, 0] = T
            np.multiply(kc, U, out=out[:, 1])
            out[:, 1] += ks * V
            np.multiply(-kc, T, out=out[:, 2])
            np.multiply(-ks, T, out=out[:, 3])
            return out.ravel().copy()

        order = np.argsort(s)
        sol = solve_ivp(rhs, (0.0, 1.0), y0, method="DOP853", t_eval=None, dense_output=True,
                        rtol=self.rtol, atol=self.atol)
        if not sol.success:  # pragma: no cover
            raise RuntimeError(f"{self!r}: Frenet–Serret integration failed: {sol.message}")
        Y = sol.sol(s[order]).T.reshape(s.size, M, 4, 3)[:, :, 0, :]  # (P, M, 3)
        out = np.empty_like(Y)
        out[order] = Y
        out = out.transpose(1, 0, 2)
        return out[0] if scalar else out

    def _coefficients(self, s: np.ndarray) -> np.ndarray:
        key = s.tobytes()
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        grid = 2 * np.pi * np.arange(self.n_phases) / self.n_phases
        coeff = np.fft.rfft(self.integrate(s, grid), axis=0) / self.n_phases  # (M/2+1, P, 3)
        coeff[1:-1] *= 2.0  # one-sided spectrum of a real signal; the Nyquist term stays single
        self._cache[key] = coeff
        if len(self._cache) > 16:
            self._cache.popitem(last=False)
        return coeff

    def _evaluate(self, s: np.ndarray, t, derivative: bool) -> np.ndarray:
        """Interpolated positions (``derivative`` False) or velocities at phase(s) ``t``:
        (P, 3) for a scalar ``t``, (M, P, 3) for an (M,) array."""
        s = np.asarray(s, dtype=float)
        c = self._coefficients(s)
        m = np.arange(c.shape[0])
        tt = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        if derivative:
            e = 1j * m * np.exp(1j * m * tt)
            e[:, -1] = 0.0  # the Nyquist mode has no well-defined derivative (and is ~0 anyway)
        else:
            e = np.exp(1j * m * tt)
            e[:, -1] = np.cos(m[-1] * tt[:, 0])  # Nyquist: the real cosine interpolant
        out = np.real(np.einsum("tm,mpc->tpc", e, c))
        return out[0] if np.ndim(t) == 0 else out

    def half_beat_symmetry(self) -> np.ndarray | None:
        """Rotation R with shape(t + π) = R shape(t), if any: for κ0 = 0 (any torsion) the
        rotation by π about ξ3, else None.

        With κ0 = 0, κ(s, t + π) = −κ(s, t). The Frenet frame (T, −N, −B) of a curve with
        curvature κ and torsion τ is a Frenet frame of curvature −κ and the same τ, starting
        from (e3, −e1, −e2) = R (e3, e1, e2); so the curve of −κ from (e3, e1, e2) is R times
        the curve of κ.
        """
        return np.diag([-1.0, -1.0, 1.0]) if self.kappa0 == 0.0 else None

    def sample(self, s: np.ndarray, phases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centreline and material velocity at many phases at once, (M, P, 3) each [L, L/rad]."""
        phases = np.atleast_1d(np.asarray(phases, dtype=float))
        return self._evaluate(s, phases, False), self._evaluate(s, phases, True)

    def centreline(self, s: np.ndarray, t: float) -> np.ndarray:
        return self._evaluate(s, float(t), derivative=False)

    def velocity(self, s: np.ndarray, t: float) -> np.ndarray:
        return self._evaluate(s, float(t), derivative=True)
