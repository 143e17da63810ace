"""One table per track with everything the toolkit measures (SPEC s9, ``spermtrack analyze``).

For now the orientation and path observables of :mod:`spermtrack.observables`; the path
mode (:mod:`spermtrack.classify`) and CASA (:mod:`spermtrack.casa`) columns are joined on
``track_id`` as those modules land.
"""
from __future__ import annotations

import pandas as pd

from .observables import estimate
from .tracks import Tracks


def analyze(tracks: Tracks, beat_frequency: float | dict | None = None, n_boot: int = 200, ci: float = 0.9,
            seed: int = 0, n_jobs: int = 1, progress=None) -> pd.DataFrame:
    """All per-track observables of ``tracks``, one row per track (input order).

    Parameters
    ----------
    tracks : Tracks
        Canonical track table (lab data or simulation).
    beat_frequency : float or dict, optional
        Beat frequency [Hz] (all tracks, or per track id); default from the sidecar, else
        estimated per track.
    n_boot, ci, seed
        Bootstrap replicates, interval coverage and seed (see
        :func:`spermtrack.observables.estimate`).
    n_jobs : int
        Worker processes (0: all available cores).
    progress : callable, optional
        ``progress(done, total)`` after every batch of tracks.

    Returns
    -------
    pandas.DataFrame
        The columns of :func:`spermtrack.observables.estimate` (``status`` is the
        observables' status); units in ``df.attrs["units"]``.
    """
    obs = estimate(tracks, beat_frequency=beat_frequency, n_boot=n_boot, ci=ci, seed=seed, n_jobs=n_jobs,
                   progress=progress)
    return obs
