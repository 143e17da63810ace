"""Convergence study of the discretisation: how far a resolution is from the converged answer.

:func:`convergence_study` simulates one swimmer at a base discretisation, at refined point
counts (ε fixed) and at a refined reference, and at ε/2 with the base point counts, and reports
for each the beat-mean body velocities, the exact observables ψ and speed, the cost of one solve
and the change from the reference (refinements) or from the base (ε/2).  ``python -m sim.bench
--convergence`` and ``spermtrack simulate --convergence`` print it.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import replace

import numpy as np

from .geometry import CoarseQuadratureWarning, Discretisation, Head
from .mobility import MobilitySolver
from .simulate import Simulation

__all__ = ["convergence_study", "format_study"]

TWO_PI = 2 * np.pi


def _run(waveform, head: Head, disc: Discretisation, n_phases: int, label: str) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoarseQuadratureWarning)
        solver = MobilitySolver(waveform, head, disc)
    phases = TWO_PI * np.arange(n_phases) / n_phases
    c0, t0 = time.process_time(), time.perf_counter()
    U, Om = solver.velocities(phases)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    res = Simulation.from_velocities(lambda p: solver.velocities(p) if len(p) != n_phases
                                     or not np.allclose(p, phases) else (U, Om),
                                     n_phases=n_phases, waveform=waveform, head=head, disc=disc)
    ex = res.exact
    return {"label": label, "eps": disc.eps, "n_force": disc.n_force, "n_quad": disc.n_quad,
            "n_unknowns": solver.n_unknowns, "quadrature": solver.quadrature["status"],
            "solve_ms": 1e3 * wall / n_phases, "solve_cpu_ms": 1e3 * cpu / n_phases,
            "U": U, "Omega": Om, "U_mean": U.mean(0), "Omega_mean": Om.mean(0),
            "speed": ex["progressive_speed"],
            "psi_deg": np.array([ex["psi1_deg"], ex["psi2_deg"], ex["psi3_deg"]]),
            "roll_per_beat_deg": ex["roll_per_beat_deg"]}


def _changes(row: dict, ref: dict) -> dict:
    def rel(a, b):
        return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))

    # worst phase-wise change of each component, relative to that component's largest magnitude
    # over the beat (the small normal velocity component is where layouts differ most)
    comp = np.abs(row["U"] - ref["U"]).max(0) / np.maximum(np.abs(ref["U"]).max(0), 1e-300)
    return {"dU_mean": rel(row["U_mean"], ref["U_mean"]),
            "dOmega_mean": rel(row["Omega_mean"], ref["Omega_mean"]),
            "dU_phase_max": float(np.abs(row["U"] - ref["U"]).max() / np.abs(ref["U"]).max()),
            "dU_component_max": float(comp.max()),
            "dOmega_phase_max": float(np.abs(row["Omega"] - ref["Omega"]).max()
                                      / np.abs(ref["Omega"]).max()),
            "dspeed": float(row["speed"] / ref["speed"] - 1) if ref["speed"] else float("nan"),
            "dpsi_deg": float(np.abs(row["psi_deg"] - ref["psi_deg"]).max())}


def convergence_study(waveform, head: Head | None = None, disc: Discretisation | None = None,
                      factors=(1.0, 1.5, 2.0), reference: float = 3.0, eps_factor: float = 0.5,
                      n_phases: int = 16) -> list[dict]:
    """Change of U, Ω, ψ and speed under refinement and under ε → ``eps_factor``·ε.

    Parameters
    ----------
    waveform : Waveform
    head, disc : optional
        Head and base discretisation (defaults ``Head()``, ``Discretisation()``).
    factors : sequence of float
        Refinement factors of the point counts (:meth:`Discretisation.refined`, ε fixed).
    reference : float
        Refinement factor of the reference solution (the "converged" answer at this ε).
    eps_factor : float or None
        Also solve at ``eps_factor``·ε with the base point counts (None: skip).
    n_phases : int
        Phase samples per beat (ψ and speed converge in M much faster than in the points).

    Returns
    -------
    list of dict
        One row per discretisation: ``label``, ``eps`` [L], point counts, ``quadrature``
        status, ``solve_ms`` / ``solve_cpu_ms`` (one solve, wall and CPU), ``U_mean``,
        ``Omega_mean`` (per rad), ``speed`` [L/beat], ``psi_deg`` (3,), and the changes
        ``dU_mean``, ``dOmega_mean`` (relative, beat means), ``dU_phase_max``,
        ``dOmega_phase_max`` (worst phase, relative to the largest value), ``dU_component_max``
        (worst phase and component, relative to that component's largest value), ``dspeed``
        (relative) and ``dpsi_deg`` (largest |Δψ_i|) from ``compared_to``: the reference for
        refinements, the base for the ε row.
    """
    head = Head() if head is None else head
    disc = Discretisation() if disc is None else disc
    ref = _run(waveform, head, disc.refined(reference), n_phases, f"x{reference:g} (reference)")
    rows = []
    base = None
    for f in factors:
        r = _run(waveform, head, disc.refined(f), n_phases, f"x{f:g}")
        r.update(_changes(r, ref), compared_to=ref["label"])
        rows.append(r)
        if f == 1.0:
            base = r
    ref.update(_changes(ref, ref), compared_to=ref["label"])
    rows.append(ref)
    if eps_factor is not None:
        base = base or _run(waveform, head, disc, n_phases, "x1")
        r = _run(waveform, head, replace(disc, eps=disc.eps * eps_factor), n_phases,
                 f"x1, eps x{eps_factor:g}")
        r.update(_changes(r, base), compared_to=base["label"])
        rows.append(r)
    return rows


def format_study(rows: list[dict]) -> str:
    """The study as a plain-text table (one line per discretisation)."""
    head = (f"{'discretisation':<22}{'N':>6}{'unknowns':>9}{'quad':>7}{'solve ms':>10}"
            f"{'speed L/beat':>13}{'psi3 deg':>10}{'dU mean':>9}{'dU phase':>9}{'dU comp':>9}"
            f"{'dOm mean':>9}{'dspeed':>9}{'dpsi deg':>9}  vs")
    lines = [head]
    for r in rows:
        lines.append(f"{r['label']:<22}{r['n_force']:>6}{r['n_unknowns']:>9}{r['quadrature']:>7}"
                     f"{r['solve_ms']:>10.2f}{r['speed']:>13.5f}{r['psi_deg'][2]:>10.3f}"
                     f"{r['dU_mean']:>9.2%}{r['dU_phase_max']:>9.2%}{r['dU_component_max']:>9.2%}"
                     f"{r['dOmega_mean']:>9.2%}{r['dspeed']:>9.2%}{r['dpsi_deg']:>9.3f}"
                     f"  {r['compared_to']}")
    return "\n".join(lines)
