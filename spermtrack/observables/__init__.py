"""Orientation and path observables of tracks (SPEC s4), with uncertainties and per-track status.

>>> from spermtrack.observables import estimate
>>> obs = estimate(tracks)            # one row per track; units in obs.attrs["units"]

Modules: :mod:`.precession` (precession axis, roll, psi), :mod:`.path` (central axis,
helix, speed), :mod:`.beat` (beat frequency), :mod:`.sampling` (beat-phase bins, average
path), :mod:`.bootstrap` (block bootstrap), :mod:`.driver` (the per-track driver).
"""
from .driver import COLUMNS, Options, column_units, estimate, estimate_track

__all__ = ["COLUMNS", "Options", "column_units", "estimate", "estimate_track"]
