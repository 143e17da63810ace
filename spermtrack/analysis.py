"""One table per track with everything the toolkit measures (``spermtrack analyze``).

The orientation and path observables of :mod:`spermtrack.observables`, the path mode of
:mod:`spermtrack.classify` and the 3D/2D CASA parameters of :mod:`spermtrack.casa`, joined on
``track_id``. Each part keeps its own status column (``status``, ``mode_status``,
``casa_status``), so one part failing for a track never hides the others.

:func:`infer_asymmetry` is the observables followed by the lookup-table inference of
:mod:`spermtrack.lut` (``spermtrack infer-asymmetry``). Both run in worker processes or on a
Dask cluster (``n_jobs``, ``scheduler``; :mod:`spermtrack.parallel`), each worker doing every
part for its own whole tracks, with the same result as one process.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from .tracks import Tracks

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


def _casa_columns(tracks: Tracks, fps: float | None, window_s: float | None, species=None) -> "pd.DataFrame":
    """CASA columns; when no sampling rate can be found, every track says so in casa_status."""
    import pandas as pd

    from .casa import casa

    try:
        table = casa(tracks, fps=fps, window_s=window_s, species=species)
    except ValueError as exc:  # e.g. no sampling rate anywhere: reported, not fatal
        table = pd.DataFrame({"track_id": tracks.track_ids, "casa_status": f"not computed: {exc}"})
    return table.drop(columns=["fps"], errors="ignore").rename(columns={"window_s": "casa_window_s"})


def analyze(tracks: Tracks, beat_frequency: float | dict | None = None, n_boot: int = 200, ci: float = 0.9,
            seed: int = 0, n_jobs: int | None = 1, progress=None, fps: float | None = None,
            casa_window_s: float | None = None, stage=None, scheduler=None, species=None) -> "pd.DataFrame":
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
    n_jobs : int or None
        Worker processes (0 or None: all available cores; used from
        :data:`spermtrack.parallel.MIN_PARALLEL_ROWS` rows). Each worker computes every part
        for its tracks.
    progress : callable, optional
        ``progress(done, total)`` after every batch of tracks (every partition with workers).
    stage : callable, optional
        ``stage(name)`` when the analysis moves on to the next part (``"CASA"``, ``"path modes"``;
        in one process only).
    fps : float, optional
        Sampling rate for CASA [frames per time unit]; default from the sidecar.
    casa_window_s : float, optional
        CASA averaging window [s]; default one beat period if known, else 1/6 s.
    scheduler : None, "local", str or distributed.Client
        Run on a Dask cluster (:mod:`spermtrack.parallel`), partitioned by whole tracks.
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
    from .casa.driver import resolve_fps
    from .classify import classify
    from .observables import estimate
    from .parallel import map_partitions, parallel_worth_it

    if parallel_worth_it(tracks, n_jobs, scheduler):
        if fps is None:  # one sampling rate for every part (or the reason there is none)
            try:
                fps = resolve_fps(tracks)[0]
            except ValueError:
                pass
        return map_partitions(analyze, tracks, n_jobs=n_jobs, scheduler=scheduler, progress=progress,
                              beat_frequency=beat_frequency, n_boot=n_boot, ci=ci, seed=seed, fps=fps,
                              casa_window_s=casa_window_s, species=species)
    obs = estimate(tracks, beat_frequency=beat_frequency, n_boot=n_boot, ci=ci, seed=seed, progress=progress)
    units = dict(obs.attrs.get("units", {}))
    if stage:
        stage("CASA")
    casa_table = _casa_columns(tracks, fps, casa_window_s, species)
    units.update(casa_table.attrs.get("units", {}))
    if stage:
        stage("path modes")
    modes = classify(tracks, beat_frequency=beat_frequency)
    units.update(modes.attrs.get("units", {}))
    for part in (obs, modes, casa_table):  # ids are text in every part, also when there are no tracks
        part["track_id"] = part["track_id"].astype(str)
    table = (obs.merge(modes, on="track_id", how="left", validate="one_to_one")
             .merge(casa_table, on="track_id", how="left", validate="one_to_one"))
    table.attrs["units"] = units
    return table


def analyze_partitions(parts, n_jobs: int | None = 1, scheduler=None, progress=None, stage=None,
                       **kwargs) -> "tuple[pd.DataFrame, list]":
    """:func:`analyze` of a file read partition by partition (:func:`spermtrack.io.iter_tracks`).

    The partitions are read one at a time and analysed in this process or, with ``n_jobs`` > 1,
    by worker processes, each taking the next partition when it is free (at most two partitions
    per worker are held at a time), likewise on a Dask cluster (``scheduler``; see
    :func:`spermtrack.parallel.map_track_partitions`). Every track is computed on its own, so the table equals :func:`analyze` of the whole
    file when its sampling rate is known (sidecar or ``fps=``); otherwise each partition finds
    it in its own timestamps.

    Parameters
    ----------
    parts : TrackPartitions
        From :func:`spermtrack.io.iter_tracks` (any iterable of :class:`~spermtrack.Tracks`
        with ``len()`` works).
    n_jobs, scheduler
        Worker processes or a Dask cluster (:mod:`spermtrack.parallel`).
    progress : callable, optional
        ``progress(tracks_done, n_tracks)``.
    stage : callable, optional
        ``stage(name)`` as in :func:`analyze` (in one process only).
    **kwargs
        The other arguments of :func:`analyze` (``beat_frequency``, ``n_boot``, ``fps``, ...).

    Returns
    -------
    (table, problems)
        The :func:`analyze` table (tracks in id order, as :func:`analyze` of the whole file
        gives them) and the import problems: ``parts.problems``, then each partition's.
    """
    from .parallel import map_track_partitions

    return map_track_partitions(analyze, parts, n_jobs=n_jobs, scheduler=scheduler, progress=progress,
                                local_kwargs={"stage": stage}, **kwargs)


def _infer_tracks(tracks: Tracks, lut, estimate_options: dict, infer_options: dict, progress=None) -> tuple:
    """Observables and inference of ``tracks`` (one partition's part of :func:`infer_asymmetry`)."""
    from .lut import infer
    from .observables import estimate

    obs = estimate(tracks, progress=progress, **estimate_options)
    return obs, infer(obs, lut, **infer_options)


def _infer_arguments(lut, beat_frequency, n_boot: int, ci: float, seed: int, infer_options: dict) -> dict:
    """The lookup table and the options of :func:`_infer_tracks`; an unknown model fails here, before any work."""
    from .lut import load
    from .lut.infer import select_families
    from .lut.store import LUT

    table = lut if isinstance(lut, LUT) else load(lut)
    select_families(table, infer_options.get("models"))
    return {"lut": table, "estimate_options": {"beat_frequency": beat_frequency, "n_boot": n_boot, "ci": ci, "seed": seed},
            "infer_options": {"ci": ci, **infer_options}}


def infer_asymmetry_partitions(parts, lut=None, beat_frequency: float | dict | None = None, n_boot: int = 200,
                               ci: float = 0.9, seed: int = 0, n_jobs: int | None = 1, scheduler=None,
                               progress=None, **infer_options) -> "tuple[pd.DataFrame, pd.DataFrame, list]":
    """:func:`infer_asymmetry` of a file read partition by partition (:func:`spermtrack.io.iter_tracks`).

    As :func:`analyze_partitions`: one partition at a time in this process, or the next free
    worker's (``n_jobs``, ``scheduler``); the tables equal those of :func:`infer_asymmetry` of
    the whole file. ``progress(tracks_done, n_tracks)`` after each partition.

    Returns
    -------
    (observables, inference, problems)
        The two tables of :func:`infer_asymmetry` and the import problems (``parts.problems``,
        then each partition's).
    """
    from .parallel import map_track_partitions

    (obs, res), problems = map_track_partitions(_infer_tracks, parts, n_jobs=n_jobs, scheduler=scheduler,
                                                progress=progress,
                                                **_infer_arguments(lut, beat_frequency, n_boot, ci, seed, infer_options))
    return obs, res, problems


def infer_asymmetry(tracks: Tracks, lut=None, beat_frequency: float | dict | None = None, n_boot: int = 200,
                    ci: float = 0.9, seed: int = 0, n_jobs: int | None = 1, scheduler=None, progress=None,
                    **infer_options) -> "tuple[pd.DataFrame, pd.DataFrame]":
    """Observables and waveform-asymmetry inference of every track.

    Parameters
    ----------
    tracks : Tracks
        Canonical track table with orientation.
    lut : LUT or path, optional
        Lookup table (default: the bundled one), see :func:`spermtrack.lut.infer`.
    beat_frequency, n_boot, ci, seed
        As :func:`spermtrack.observables.estimate`; ``ci`` is also the inference's coverage.
    n_jobs, scheduler
        Worker processes or a Dask cluster, as :func:`analyze`: each worker estimates and infers
        for its own whole tracks (the inference, 4 x 21-26 ms per track against the default
        table, costs far more than the observables).
    progress : callable, optional
        ``progress(done, total)``: after every batch of the observables in one process, after
        every partition with workers.
    **infer_options
        Passed to :func:`spermtrack.lut.infer` (``models``, ``xi1_sign``, ...).

    Returns
    -------
    (observables, inference) : tuple of pandas.DataFrame
        The :func:`~spermtrack.observables.estimate` table (one row per track) and the
        :func:`~spermtrack.lut.infer` table (one row per track and model family).
    """
    from .parallel import map_partitions

    return map_partitions(_infer_tracks, tracks, n_jobs=n_jobs, scheduler=scheduler, progress=progress,
                          **_infer_arguments(lut, beat_frequency, n_boot, ci, seed, infer_options))
