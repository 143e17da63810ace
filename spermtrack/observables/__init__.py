"""Orientation and path observables of tracks, with uncertainties and per-track status.

>>> from spermtrack.observables import estimate
>>> obs = estimate(tracks)            # one row per track; units in obs.attrs["units"]

Modules: :mod:`.precession` (precession axis, roll, psi), :mod:`.path` (central axis,
helix, speed), :mod:`.beat` (beat frequency), :mod:`.sampling` (beat-phase bins, blocks,
grouped sums), :mod:`.bootstrap` (block bootstrap), :mod:`.batch` (the estimation steps over a batch of
stacked tracks), :mod:`.driver` (checks, statuses, the public API).
"""
from .driver import COLUMNS, Options, column_units, estimate, estimate_track

__all__ = ["COLUMNS", "Options", "column_units", "estimate", "estimate_track"]
