"""One table per track with everything the toolkit measures (SPEC s9, ``spermtrack analyze``).

The orientation and path observables of :mod:`spermtrack.observables`, the path mode of
:mod:`spermtrack.classify` and the 3D/2D CASA parameters of :mod:`spermtrack.casa`, joined on
``track_id``. Each part keeps its own status column (``status``, ``mode_status``,
``casa_status``), so one part failing for a track never hides the others.
"""
from __future__ import annotations

import pandas as pd

from .casa import casa
from .classify import classify
from .observables import estimate
from .tracks import Tracks


def _casa_columns(tracks: Tracks, fps: float | None, window_s: float | None, species=None) -> pd.DataFrame:
    """CASA columns; when no sampling rate can be found, every track says so in casa_status."""
    try:
        table = casa(tracks, fps=fps, window_s=window_s, species=species)
    except ValueError as exc:  # e.g. no sampling rate anywhere: reported, not fatal
        table = pd.DataFrame({"track_id": tracks.track_ids, "casa_status": f"not computed: {exc}"})
    return table.drop(columns=["fps"], errors="ignore").rename(columns={"window_s": "casa_window_s"})


def analyze(tracks: Tracks, beat_frequency: float | dict | None = None, n_boot: int = 200, ci: float = 0.9,
            seed: int = 0, n_jobs: int = 1, progress=None, fps: float | None = None,
            casa_window_s: float | None = None, stage=None, species=None) -> pd.DataFrame:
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
        Worker processes for the observables and the path modes (0: all available cores).
    progress : callable, optional
        ``progress(done, total)`` after every batch of tracks.
    stage : callable, optional
        ``stage(name)`` when the analysis moves on to the next part (``"CASA"``, ``"path modes"``).
    fps : float, optional
        Sampling rate for CASA [frames per time unit]; default from the sidecar.
    casa_window_s : float, optional
        CASA averaging window [s]; default one beat period if known, else 1/6 s.
    species : str or SpeciesPreset, optional
        CASA class criteria (:func:`spermtrack.casa.casa`); default the sidecar's, else human.

    Returns
    -------
    pandas.DataFrame
        The columns of :func:`spermtrack.observables.estimate` (``status`` is the
        observables' status), then those of :func:`spermtrack.classify.classify` (``mode``,
        ``mode_confidence``, ``mode_status``, probabilities, ``path_*`` features), then those of
        :func:`spermtrack.casa.casa` (``fps`` dropped,
        ``window_s`` renamed ``casa_window_s``); units in ``df.attrs["units"]``.
    """
    obs = estimate(tracks, beat_frequency=beat_frequency, n_boot=n_boot, ci=ci, seed=seed, n_jobs=n_jobs,
                   progress=progress)
    units = dict(obs.attrs.get("units", {}))
    if stage:
        stage("CASA")
    casa_table = _casa_columns(tracks, fps, casa_window_s, species)
    units.update(casa_table.attrs.get("units", {}))
    if stage:
        stage("path modes")
    modes = classify(tracks, beat_frequency=beat_frequency, n_jobs=n_jobs)
    units.update(modes.attrs.get("units", {}))
    table = (obs.merge(modes, on="track_id", how="left", validate="one_to_one")
             .merge(casa_table, on="track_id", how="left", validate="one_to_one"))
    table.attrs["units"] = units
    return table
