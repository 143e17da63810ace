"""What one LUT grid point computes: a simulation and its observables (runs on a worker).

:func:`simulate_point` is the default point function of :func:`spermtrack.lut.build`:
one ``sim.simulate`` (exact observables from the screw decomposition, dimensionless:
L, beats, deg) plus the 3D and 2D CASA values of a dimensional track made from that
simulation (``settings["track"]``: flagellum length, beat frequency, fps, duration,
view axis), computed by :func:`spermtrack.casa.casa_parameters` -- the same code lab
tracks go through.
"""
from __future__ import annotations

import math

import numpy as np

CASA_PARAMETERS = ["VCL", "VSL", "VAP", "LIN", "STR", "WOB", "ALH_mean", "ALH_max", "BCF"]


def flatten_exact(exact: dict) -> dict:
    """``res.exact`` -> flat scalar columns (vectors become ``_x, _y, _z``)."""
    out = {}
    for k, v in exact.items():
        if isinstance(v, (list, tuple, np.ndarray)):
            for c, x in zip("xyz", np.asarray(v, float).ravel()):
                out[f"{k}_{c}"] = float(x)
        elif isinstance(v, (bool, np.bool_)):
            out[k] = bool(v)
        elif v is None:
            out[k] = math.nan
        else:
            out[k] = float(v)
    return out


def waveform(point: dict):
    """The ``sim`` waveform of a grid point."""
    import sim

    if point["model"] == "xyz":
        return sim.XYZWaveform(k=point["k"], B=point["asymmetry"], alpha=point["out_of_plane"],
                               length_convention=point.get("length_convention", "arclength"))
    return sim.KappaWaveform(kappa0=point["asymmetry"], tau=point["out_of_plane"], k=point["k"])


def casa_columns(positions_um: np.ndarray, fps: float, window_s: float, view_axis: str = "z") -> dict:
    """3D, 2D (projection along ``view_axis``) and relative-deviation CASA columns of one track."""
    from spermtrack.casa import casa_parameters

    drop = "xyz".index(view_axis)
    p3 = casa_parameters(positions_um, fps, window_s)
    p2 = casa_parameters(np.delete(positions_um, drop, axis=1), fps, window_s)
    out = {}
    for name in CASA_PARAMETERS:
        v3, v2 = float(p3.get(name, math.nan)), float(p2.get(name, math.nan))
        out[f"casa_{name}_3d"] = v3
        out[f"casa_{name}_2d"] = v2
        out[f"casa_{name}_dev"] = (v2 - v3) / v3 if v3 != 0 and math.isfinite(v3) else math.nan
    return out


def _initial_rotation(res, direction) -> "object":
    """Body->lab rotation at t = 0 that lays the precession (screw) axis along ``direction``."""
    from scipy.spatial.transform import Rotation

    _, rot = res.trajectory(np.array([0.0, 2 * np.pi]))
    g = rot[1] * rot[0].inv()          # rotation over one beat, lab frame, started at R0 = I
    axis = g.as_rotvec()
    if np.linalg.norm(axis) < 1e-12:  # no rotation: lay the mean swimming direction instead
        pos, _ = res.trajectory(np.array([0.0, 2 * np.pi]))
        axis = pos[1] - pos[0]
    if np.linalg.norm(axis) < 1e-15:
        return Rotation.identity()
    r, _ = Rotation.align_vectors([direction], [axis / np.linalg.norm(axis)])
    return r


def simulate_point(point: dict, settings: dict) -> dict:
    """Simulate one grid point; returns flat observables (+ ``_provenance``).

    Parameters
    ----------
    point : dict
        ``model``, ``k``, ``asymmetry`` (B or kappa0), ``out_of_plane`` (alpha or tau),
        ``length_convention``.
    settings : dict
        ``head`` / ``discretisation`` (keyword arguments of ``sim.Head`` / ``sim.Discretisation``,
        None for defaults), ``n_phases``, ``casa`` (bool) and ``track`` (see
        :data:`spermtrack.lut.build.DEFAULT_TRACK`).

    Returns
    -------
    dict
        Exact observables (L, beats, deg), CASA columns (um, um/s, Hz) when ``casa``, and
        ``_provenance`` (head, discretisation, eps, n_phases of the simulation).
    """
    import sim
    from sim.allocator import keep_freed_memory

    keep_freed_memory()  # once per worker process: no page faults on the solver's temporaries
    head = sim.Head(**settings["head"]) if settings.get("head") else sim.Head()
    disc = sim.Discretisation(**settings["discretisation"]) if settings.get("discretisation") else sim.Discretisation()
    res = sim.simulate(waveform(point), head=head, disc=disc, n_phases=settings.get("n_phases"))
    out = flatten_exact(res.exact)
    meta = res.metadata()
    if settings.get("casa"):
        tr = settings["track"]
        r0 = _initial_rotation(res, np.asarray(tr["central_axis"], float))
        # the positions of res.track_table(...) without the table (orientations, sidecar)
        from sim.tracks import track_positions

        _, pos = track_positions(res, fps=tr["fps"], duration_s=tr["duration_s"], beat_hz=tr["beat_frequency_hz"],
                                 length_um=tr["flagellum_length_um"], R0=r0)
        window = tr["window_s"] if tr.get("window_s") else 1.0 / tr["beat_frequency_hz"]
        out.update(casa_columns(pos, tr["fps"], window, tr.get("view_axis", "z")))
    disc_meta = meta.get("discretisation", {})
    out["_provenance"] = {"head": meta.get("head", {}), "discretisation": disc_meta,
                          "eps": disc_meta.get("eps") if isinstance(disc_meta, dict) else None,
                          "n_phases": meta.get("n_phases"), "casa": bool(settings.get("casa"))}
    return out
