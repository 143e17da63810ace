"""Synthetic noisy track sets with known waveform parameters (examples, accuracy study, tests).

One ``sim.simulate`` per cell, then ``Simulation.track_table`` with measurement noise, a
random initial orientation and position per cell, all in one canonical
:class:`~spermtrack.Tracks` whose sidecar records each cell's true parameters and exact
observables.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from ..tracks import Tracks
from .point import flatten_exact, waveform


def _point(cell: dict) -> dict:
    return {"model": cell["model"], "k": float(cell.get("k", 2 * np.pi)), "asymmetry": float(cell["asymmetry"]),
            "out_of_plane": float(cell["out_of_plane"]), "length_convention": cell.get("length_convention", "arclength")}


def simulate(cells: list[dict], n_phases: int | None = None, disc: dict | None = None) -> list:
    """One ``sim.Simulation`` per cell (the expensive step; reuse it for many noisy tracks)."""
    import sim

    d = sim.Discretisation(**disc) if disc else sim.Discretisation()
    return [sim.simulate(waveform(_point(c)), disc=d, n_phases=n_phases) for c in cells]


def simulate_cells(cells: list[dict], *, fps: float = 50.0, duration_s: float = 10.0, length_um: float = 45.0,
                   beat_hz: float = 10.0, noise_pos_um: float = 0.3, noise_orient_deg: float = 3.0,
                   seed: int = 0, n_phases: int | None = None, disc: dict | None = None,
                   simulations: list | None = None) -> Tracks:
    """Noisy dimensional tracks of simulated cells.

    Parameters
    ----------
    cells : list of dict
        Each with ``model`` ("xyz"|"kappa"), ``asymmetry`` (B or kappa0), ``out_of_plane``
        (alpha or tau), optional ``k`` (default 2 pi), ``track_id``, ``length_convention``.
    fps : float
        Frames per second (the observables need at least 3 frames per beat).
    duration_s : float
        Track duration, s.
    length_um, beat_hz : float
        Flagellum length (um) and beat frequency (Hz) that make the simulation dimensional.
    noise_pos_um : float
        Gaussian position noise per coordinate, um.
    noise_orient_deg : float
        Orientation noise sigma per rotation-vector component, deg (see ``sim.tracks``).
    seed : int
        Seed of the initial orientations/positions and of the noise.
    n_phases : int, optional
        Phases per beat of the mobility solve (simulator default when None).
    disc : dict, optional
        ``sim.Discretisation`` keyword arguments.
    simulations : list of sim.Simulation, optional
        Precomputed :func:`simulate` results for ``cells`` (same order): only the sampling and
        noise are then redone.

    Returns
    -------
    Tracks
        Canonical table (um, s, quaternions) with ``meta["simulation"]["cells"]``: per track the
        parameters and exact observables (L, beats, deg).
    """
    rng = np.random.default_rng(seed)
    sims = simulations if simulations is not None else simulate(cells, n_phases=n_phases, disc=disc)
    if len(sims) != len(cells):
        raise ValueError(f"{len(sims)} simulations for {len(cells)} cells")
    frames, truth, meta = [], {}, {}
    for i, (cell, res) in enumerate(zip(cells, sims)):
        point = _point(cell)
        tid = str(cell.get("track_id", f"cell{i + 1:02d}"))
        r0 = Rotation.random(random_state=int(rng.integers(2**31)))
        x0 = rng.uniform(-100, 100, 3)
        df, meta = res.track_table(fps=fps, duration_s=duration_s, length_um=length_um, beat_hz=beat_hz,
                                   track_id=tid, R0=r0, x0=x0, noise_pos=noise_pos_um,
                                   noise_orient_deg=noise_orient_deg, seed=int(rng.integers(2**31)))
        frames.append(df)
        truth[tid] = {**point, "asymmetry_name": "B" if point["model"] == "xyz" else "kappa0",
                      "out_of_plane_name": "alpha" if point["model"] == "xyz" else "tau",
                      "exact": flatten_exact(res.exact)}
    sim_meta = {k: v for k, v in meta.get("simulation", {}).items() if k in ("head", "discretisation", "n_phases")}
    sim_meta["cells"] = truth
    meta_out = {"fps": fps, "beat_frequency_hz": beat_hz, "flagellum_length_um": length_um,
                "units": {"length": "um", "time": "s"}, "source_format": "simulation", "species": "synthetic",
                "simulation": sim_meta,
                "noise": {"position_um": noise_pos_um, "orientation_deg": noise_orient_deg, "seed": seed}}
    return Tracks(pd.concat(frames, ignore_index=True), meta_out)


def truth_table(tracks: Tracks) -> pd.DataFrame:
    """True parameters of a :func:`simulate_cells` track set: one row per track."""
    cells = tracks.meta["simulation"]["cells"]
    rows = [{"track_id": tid, "model": c["model"], "k": c["k"], "asymmetry_true": c["asymmetry"],
             "out_of_plane_true": c["out_of_plane"], **{f"exact_{k}": v for k, v in c["exact"].items()
                                                          if k in ("psi1_deg", "psi2_deg", "psi3_deg", "dT_rot_beats")}}
            for tid, c in cells.items()]
    return pd.DataFrame(rows)
