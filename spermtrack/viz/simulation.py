"""Simulations in the track table's frame and units, for the recordings and movies.

``spermtrack simulate`` writes a track table of a :class:`sim.Simulation` in L/beats or um/s,
turned by R0 and shifted by x0 (recorded in the sidecar). These helpers put the simulator's
flagellum centreline and head into that same frame and units, and read the exact observables
back from the sidecar.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..tracks import Tracks


def simulation_scale(tracks: Tracks) -> float:
    """Track length unit per flagellum length: ``flagellum_length_um`` for um tables, else 1."""
    if tracks.length_unit == "um":
        length = tracks.meta.get("flagellum_length_um")
        if not length:
            raise ValueError("a simulated track table in um needs flagellum_length_um in its metadata")
        return float(length)
    return 1.0


def simulation_phase(tracks: Tracks, rows: pd.DataFrame) -> np.ndarray:
    """Beat phase [rad] of each row: 2 pi t (t in beats) or 2 pi f t (t in s, f the beat frequency)."""
    t = rows["t"].to_numpy(float)
    if tracks.time_unit == "beat":
        return 2 * np.pi * t
    f = tracks.meta.get("beat_frequency_hz")
    if not f:
        raise ValueError("a simulated track table in seconds needs beat_frequency_hz in its metadata")
    return 2 * np.pi * float(f) * t


def simulation_centreline(simulation, tracks: Tracks, track_id: str | None = None, n_points: int = 50) -> np.ndarray:
    """Lab-frame flagellum centreline ``(n_rows, n_points, 3)`` matching a simulated track table.

    The simulator's centreline (L, starting from the identity) is put into the table's frame
    and units with the sidecar's ``simulation.initial_orientation_quat`` (R0),
    ``simulation.initial_position`` (x0) and ``flagellum_length_um``: x = x0 + scale R0 x_sim.
    Position noise added to the table is not added to the centreline.
    """
    from scipy.spatial.transform import Rotation

    tid = tracks.track_ids[0] if track_id is None else str(track_id)
    rows = tracks.track(tid)
    meta = tracks.meta.get("simulation", {}) or {}
    R0 = Rotation.from_quat(meta.get("initial_orientation_quat", [1.0, 0, 0, 0]), scalar_first=True)
    x0 = np.asarray(meta.get("initial_position", [0.0, 0, 0]), float)
    cl = np.asarray(simulation.centreline(simulation_phase(tracks, rows), n_points=n_points), float)
    return x0 + simulation_scale(tracks) * R0.apply(cl.reshape(-1, 3)).reshape(cl.shape)


def simulation_head_semi_axes(simulation, scale: float = 1.0) -> tuple[float, float, float] | None:
    """Head semi-axes (a1, a2, a3) of a simulation times ``scale``, or None when unknown."""
    head = getattr(simulation, "head", None)
    if head is None or not all(hasattr(head, a) for a in ("a1", "a2", "a3")):
        return None
    a1, a2, a3 = (scale * float(getattr(head, a)) for a in ("a1", "a2", "a3"))
    return a1, a2, a3


def exact_observables(tracks: Tracks) -> pd.DataFrame | None:
    """The exact observables of a simulated single-track table, shaped like the estimator's table.

    Read from the sidecar (``simulation.exact_track_units``, else ``simulation.exact``): scalar
    values and the precession axis as ``nx, ny, nz`` in the table's lab frame. None when the
    table is not a single simulated track.
    """
    sim_meta = tracks.meta.get("simulation") or {}
    exact = sim_meta.get("exact_track_units") or sim_meta.get("exact")
    if not exact or len(tracks) != 1:
        return None
    row: dict[str, object] = {"track_id": tracks.track_ids[0], "status": "exact (simulation)"}
    row.update({k: v for k, v in exact.items() if np.isscalar(v) and not isinstance(v, str)})
    axis = exact.get("precession_axis")
    if axis is not None and np.size(axis) == 3:
        row.update(nx=float(axis[0]), ny=float(axis[1]), nz=float(axis[2]))
    return pd.DataFrame([row])
