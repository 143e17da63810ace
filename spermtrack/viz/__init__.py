"""Seeing it: rerun recordings, MP4 movies and atlas figures.

Nothing else in spermtrack imports rerun, OpenCV video or matplotlib. This package
imports them lazily (on first use of a function), so ``import spermtrack.viz`` and
the command line start fast.

Public functions
----------------
log_tracks(tracks, path, observables=None, casa=None, ...)
    A rerun recording (``.rrd``) of a :class:`~spermtrack.Tracks`: head paths coloured
    by time, body-frame arrows, orientation orbits on a unit sphere with the precession
    axis, psi / speed / CASA time series, a default blueprint; for simulations also the
    flagellum and head surface in the lab and body frames.
log_sources([RecordingSource(name, tracks, ...), ...], path)
    One recording of several inputs, each below its own entity path (``/world/NAME/TID``).
log_simulation(simulation, path, beats=..., ...)
    The same for a :class:`sim.Simulation` (track + centreline).
read_rrd(path) / rrd_summary(path)
    Read a recording back into numpy arrays / a table of entities (tests, checks).
write_swimmer_movie(path, ...) / movie_from_simulation(simulation, path, ...)
    MP4 with the swimmer in the lab frame and in the body frame side by side.
centreline_arrays(tracks) / movie_from_tracks(tracks, path) / kymograph_pngs(kymographs, folder)
    An imported centreline (SpermQ-MF) for the recording, as an MP4, and as kymograph PNGs.
simulation_centreline(simulation, tracks) / exact_observables(tracks)
    A simulation's centreline and exact observables in its track table's frame and units.
figures.*
    Matplotlib figures for the atlas (psi against alpha, speed, dT_rot, CASA and mode maps).
"""
from __future__ import annotations

import importlib

_LAZY = {
    "log_tracks": "rerun_log",
    "log_simulation": "rerun_log",
    "log_sources": "rerun_log",
    "RecordingSource": "rerun_log",
    "drawing_plan": "rerun_log",
    "read_rrd": "rrd",
    "rrd_summary": "rrd",
    "default_blueprint": "rerun_log",
    "simulation_centreline": "simulation",
    "exact_observables": "simulation",
    "write_swimmer_movie": "movie",
    "movie_from_simulation": "movie",
    "render_frame": "movie",
    "centreline_arrays": "centreline",
    "movie_from_tracks": "centreline",
    "kymograph_pngs": "centreline",
    "figures": None,
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'spermtrack.viz' has no attribute {name!r}")
    if _LAZY[name] is None:
        return importlib.import_module(f"{__name__}.{name}")
    return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)


def __dir__():
    return __all__
