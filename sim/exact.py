"""Exact Stokes resistance of a rigid ellipsoid (Oberbeck 1876; Jeffery 1922), for validation.

Viscosity 1.  For semi-axes a1, a2, a3 let Δ(λ) = √((a1²+λ)(a2²+λ)(a3²+λ)),
χ = ∫₀^∞ dλ/Δ and α_i = ∫₀^∞ dλ/((a_i²+λ)Δ).  Then the drag for translation along axis i and the
torque for rotation about axis i are

    F_i = 16π U_i / (χ + a_i² α_i),     T_i = 16π (a_j² + a_k²) Ω_i / (3 (a_j² α_j + a_k² α_k)).

In Carlson's symmetric form χ = 2 R_F(a1², a2², a3²) and α_i = (2/3) R_D(a_j², a_k², a_i²).
A sphere of radius a gives 6πa and 8πa³.
"""
from __future__ import annotations

import numpy as np
from scipy.special import elliprd, elliprf

__all__ = ["ellipsoid_integrals", "ellipsoid_resistance"]


def ellipsoid_integrals(a1: float, a2: float, a3: float) -> tuple[float, np.ndarray]:
    """χ and (α1, α2, α3) of the ellipsoid with semi-axes a1, a2, a3 [L] (see module docstring)."""
    a2s = np.array([a1, a2, a3], dtype=float) ** 2
    chi = 2.0 * elliprf(*a2s)
    alpha = np.array([2.0 / 3.0 * elliprd(a2s[(i + 1) % 3], a2s[(i + 2) % 3], a2s[i])
                      for i in range(3)])
    return float(chi), alpha


def ellipsoid_resistance(a1: float, a2: float, a3: float) -> tuple[np.ndarray, np.ndarray]:
    """Translational and rotational resistance coefficients along the ellipsoid's own axes.

    Returns
    -------
    drag : (3,) array
        F_i / U_i [viscosity·L].
    rot : (3,) array
        T_i / Ω_i [viscosity·L³].
    """
    a = np.array([a1, a2, a3], dtype=float)
    chi, alpha = ellipsoid_integrals(*a)
    a2s = a**2
    drag = 16 * np.pi / (chi + a2s * alpha)
    j, k = [1, 2, 0], [2, 0, 1]
    rot = 16 * np.pi * (a2s[j] + a2s[k]) / (3 * (a2s[j] * alpha[j] + a2s[k] * alpha[k]))
    return drag, rot
