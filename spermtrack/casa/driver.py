"""Per-track CASA table: 3D and 2D values, deviations, classes and their disagreement."""
from __future__ import annotations

import math
import warnings
from typing import Sequence

import numpy as np
import pandas as pd

from .._isolation import failure_status, map_isolated
from ..problems import format_rows
from ..tracks import Tracks, track_row_starts
from .classes import CasaThresholds, is_hyperactivated, motility_grade
from .batch import stack_size, stacked_parameters
from .geometry import project
from .parameters import DEFAULT_WINDOW_S, OPENCASA_WINDOW_FRAMES, PARAMETERS, Mode, casa_parameters, window_frames

#: Relative tolerance on time steps against 1/fps (gaps and jitter beyond it are reported).
SAMPLING_TOLERANCE = 0.01

CLASS_COLUMNS = ["grade_3d", "grade_2d", "hyperactivated_3d", "hyperactivated_2d", "class_disagree"]
#: Which positions CASA used (conditioning provenance), the cell's motility and the species preset.
USED_COLUMNS = ["casa_frames_used", "casa_frames_filled", "casa_frames_rejected", "motility", "species"]
COLUMNS = (["track_id", "casa_status", "fps", "window_s"]
           + [f"{p}_{s}" for p in PARAMETERS for s in ("3d", "2d", "dev")] + CLASS_COLUMNS + USED_COLUMNS)


def resolve_fps(tracks: Tracks, fps: float | None = None) -> tuple[float, str]:
    """Sampling rate and where it came from: ``"argument"``, ``"meta"`` or ``"timestamps"``.

    Timestamps are used only when every track is uniformly sampled at the same rate (within
    0.1 %); a warning says so. Otherwise there is no safe guess and a ValueError says what to pass.
    """
    if fps is not None:
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        return float(fps), "argument"
    if tracks.fps:
        return float(tracks.fps), "meta"
    src = tracks.meta.get("source_file") or "track table"
    steps = [np.diff(rows["t"].to_numpy(float)) for _, rows in tracks if len(rows) > 1]
    if steps:
        dt = np.concatenate(steps)
        dt0 = float(np.median(dt))
        if dt0 > 0 and np.all(np.abs(dt - dt0) <= 1e-3 * dt0):
            derived = 1.0 / dt0
            warnings.warn(f"{src}: no fps given or in the sidecar; using {derived:.6g} frames per "
                          f"{tracks.time_unit} from the uniform timestamps", stacklevel=3)
            return derived, "timestamps"
    raise ValueError(f"{src}: no sampling rate: pass fps= (--fps) or set 'fps' in the sidecar; "
                     "the timestamps are not uniform, so it cannot be derived")


def default_window_s(tracks: Tracks, fps: float, mode: Mode = "default") -> float:
    """One beat period when the beat frequency is known, else 1/6 s; openCASA: 4 frames."""
    if mode == "opencasa":
        return OPENCASA_WINDOW_FRAMES / fps
    f = tracks.beat_frequency
    return 1.0 / float(f) if f else DEFAULT_WINDOW_S


def _class_scales(tracks: Tracks) -> tuple[float, float] | str:
    """(µm per length unit, seconds per time unit), or the reason they are unknown."""
    um: float | None = 1.0
    if tracks.length_unit != "um":
        um = tracks.meta.get("flagellum_length_um")
    s: float | None = 1.0
    if tracks.time_unit != "s":
        f = tracks.meta.get("beat_frequency_hz")
        s = 1.0 / f if f else None
    if um is None or s is None:
        return (f"motility classes need flagellum_length_um and beat_frequency_hz to convert "
                f"{tracks.length_unit}/{tracks.time_unit} to µm/s")
    return float(um), float(s)


def _sampling_problem(t: np.ndarray, index: pd.Index, fps: float) -> str | None:
    dt = np.diff(t)
    off = np.abs(dt * fps - 1.0) > SAMPLING_TOLERANCE
    if off.any():
        rows = index[1:][off]
        return (f"time steps do not match fps={fps:g} (non-uniform sampling, gaps or a wrong fps) "
                f"at rows {format_rows(rows)}; CASA needs uniformly sampled tracks")
    return None


def _classes(values: dict, scales, th: CasaThresholds | None, hyper_ok: bool = True) -> tuple[str | None, bool | None]:
    if isinstance(scales, str) or th is None:
        return None, None
    um, s = scales
    speed = um / s
    grade = motility_grade(values[th.progressive_velocity] * speed, th)
    hyper = is_hyperactivated(values["VCL"] * speed, values["LIN"], values["ALH_mean"] * um, th) if hyper_ok else None
    return grade, hyper


def _one_track(tid: str, rows: pd.DataFrame, tracks_3d: bool, fps: float, window_s: float,
               view_axis, mode: Mode, scales, th: CasaThresholds | None, species: tuple[str, bool, str] = ("", True, ""),
               motility: str | None = None, used: dict | None = None) -> dict:
    row = {"track_id": tid, "fps": fps, "window_s": window_s}
    values = {"3d": dict.fromkeys(PARAMETERS, math.nan), "2d": dict.fromkeys(PARAMETERS, math.nan)}
    notes: list[str] = []
    cols = ["x", "y", "z"] if tracks_3d else ["x", "y"]
    pos = rows[cols].to_numpy(float)
    bad = ~np.all(np.isfinite(pos), axis=1)
    problem = None
    if len(rows) < 3:
        problem = f"too short: {len(rows)} samples (CASA needs at least 3)"
    elif bad.any():
        problem = (f"non-finite positions at rows {format_rows(rows.index[bad])}; "
                   "CASA needs a gap-free track (split it or interpolate first)")
    else:
        problem = _sampling_problem(rows["t"].to_numpy(float), rows.index, fps)
    if problem is None:
        try:
            if tracks_3d:
                p3 = casa_parameters(pos, fps, window_s, mode)
                p2 = casa_parameters(project(pos, view_axis), fps, window_s, mode)
                values["3d"] = p3
            else:
                if not (isinstance(view_axis, str) and view_axis.lower() == "z"):
                    raise ValueError("2D track (no z): it can only be viewed along z")
                p2 = casa_parameters(pos, fps, window_s, mode)
                notes.append("no z: 3D values not computed")
            values["2d"] = p2
            for tag, v in (("3D", values["3d"]), ("2D", p2)):
                if v.get("note"):
                    notes.append(f"{tag}: {v['note']}")
        except ValueError as exc:
            problem = str(exc)
    return _finish_row(row, values, notes, problem, scales, th, len(rows), species, motility, used)


def _finish_row(row: dict, values: dict, notes: list[str], problem: str | None, scales,
                th: CasaThresholds | None, n_frames: int, species: tuple[str, bool, str] = ("", True, ""),
                motility: str | None = None, used: dict | None = None) -> dict:
    """Deviations, classes and status of one track from its 3D and 2D values."""
    if problem is not None:
        notes.insert(0, problem)
    for p in PARAMETERS:
        v3, v2 = values["3d"][p], values["2d"][p]
        row[f"{p}_3d"], row[f"{p}_2d"] = v3, v2
        row[f"{p}_dev"] = (v2 - v3) / v3 if (math.isfinite(v3) and math.isfinite(v2) and v3 != 0) else math.nan
    if problem is None and isinstance(scales, str):
        notes.append(scales)
    species_name, hyper_ok, species_status = species
    if motility in ("immotile", "drifting"):
        th = None
        notes.append(f"{motility}: not graded")
    elif species_status and (th is None or not hyper_ok):
        notes.append(species_status)
    row["grade_3d"], row["hyperactivated_3d"] = _classes(values["3d"], scales, th, hyper_ok)
    row["grade_2d"], row["hyperactivated_2d"] = _classes(values["2d"], scales, th, hyper_ok)
    used = used or {}
    row["casa_frames_used"] = n_frames if problem is None else 0
    row["casa_frames_filled"] = used.get("frames_filled", 0)
    row["casa_frames_rejected"] = used.get("frames_rejected", 0)
    row["motility"] = motility
    row["species"] = species_name or None
    known = [row[c] is not None for c in CLASS_COLUMNS[:4]]
    row["class_disagree"] = (bool(row["grade_3d"] != row["grade_2d"] or row["hyperactivated_3d"] != row["hyperactivated_2d"])
                             if all(known) else None)
    row["casa_status"] = "; ".join(notes) if notes else "ok"
    return row


def _stackable(tracks: Tracks, tracks_3d: bool, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Row starts, row counts and positions of the tracks, and which tracks the stacked path can take.

    Stackable: at least 3 samples, all positions finite, every time step 1/fps (within
    :data:`SAMPLING_TOLERANCE`). The others go through :func:`_one_track`, which says why.
    """
    data = tracks.data
    n = len(data)
    starts = track_row_starts(data["track_id"])[0]
    counts = np.diff(np.r_[starts, n])
    pos = data[["x", "y", "z"] if tracks_3d else ["x", "y"]].to_numpy(float)
    bad = ~np.all(np.isfinite(pos), axis=1)
    t = data["t"].to_numpy(float)
    off = np.r_[np.abs(np.diff(t) * fps - 1.0) > SAMPLING_TOLERANCE, False]  # step i -> i+1
    off[starts[1:] - 1] = False  # no step across two tracks
    ok = counts >= 3
    if n:
        ok &= ~np.logical_or.reduceat(bad | off, starts)
    return starts, counts, pos, ok


def _all_tracks(tracks: Tracks, tracks_3d: bool, fps: float, window_s: float, view_axis, mode: Mode,
                scales, th: CasaThresholds | None, species: tuple[str, bool, str], motility: dict) -> list[dict]:
    """Rows of every track in order: stacked by length where possible (:mod:`.batch`), else one by one.

    A track whose computation raises gets that error as its ``casa_status``; it never stops the others.
    """
    from ..conditioning import conditioning_counts

    ids = tracks.track_ids

    def one(tid: str, g: pd.DataFrame) -> dict:
        return map_isolated(
            lambda _: _one_track(tid, g, tracks_3d, fps, window_s, view_axis, mode, scales, th, species,
                                 motility.get(tid), conditioning_counts(tracks, tid)), [tid],
            lambda _, exc: {"track_id": tid, "casa_status": failure_status(exc), "fps": fps, "window_s": window_s})[0]

    if mode != "default" or not (tracks_3d or (isinstance(view_axis, str) and view_axis.lower() == "z")):
        return [one(str(tid), g) for tid, g in tracks]
    starts, counts, pos, ok = _stackable(tracks, tracks_3d, fps)
    w = window_frames(window_s, fps, mode)
    rows: list[dict | None] = [None] * len(starts)
    for n in np.unique(counts[ok]):
        members = np.flatnonzero(ok & (counts == n))
        per_stack = stack_size(int(n))
        for c0 in range(0, len(members), per_stack):
            group = members[c0:c0 + per_stack]
            P = pos[starts[group][:, None] + np.arange(n)]
            try:
                p2, notes2 = stacked_parameters(project(P, view_axis) if tracks_3d else P, fps, w)
                p3, notes3 = stacked_parameters(P, fps, w) if tracks_3d else (None, [""] * len(group))
            except Exception:  # the group goes track by track, where the failing one is named
                ok[group] = False
                continue
            for j, i in enumerate(group):
                values = {"3d": {p: float(p3[p][j]) for p in PARAMETERS} if p3 is not None
                          else dict.fromkeys(PARAMETERS, math.nan),
                          "2d": {p: float(p2[p][j]) for p in PARAMETERS}}
                notes = [] if tracks_3d else ["no z: 3D values not computed"]
                notes += [f"{tag}: {note}" for tag, note in (("3D", notes3[j]), ("2D", notes2[j])) if note]
                tid = str(ids[i])
                rows[i] = _finish_row({"track_id": tid, "fps": fps, "window_s": window_s}, values, notes,
                                      None, scales, th, int(n), species, motility.get(tid),
                                      conditioning_counts(tracks, tid))
    for i in np.flatnonzero(~ok):
        g = tracks.data.iloc[starts[i]:starts[i] + counts[i]]
        rows[i] = one(str(ids[i]), g)
    return [r for r in rows if r is not None]


def casa(tracks: Tracks | pd.DataFrame, fps: float | None = None, window_s: float | None = None,
         view_axis: str | Sequence[float] = "z", mode: Mode = "default",
         thresholds: CasaThresholds | dict | None = None, species=None, n_jobs: int | None = 1,
         scheduler=None) -> pd.DataFrame:
    """3D and 2D CASA parameters of every track, their deviation and the motility classes.

    Parameters
    ----------
    tracks : Tracks or pandas.DataFrame
        Canonical track table (a DataFrame is wrapped in :class:`~spermtrack.Tracks` with default
        metadata). Positions in the table's length unit (µm, or L for dimensionless simulations).
    fps : float, optional
        Sampling rate, frames per time unit (s, or beat). Default: the sidecar's ``fps``; if
        absent and all timestamps are uniform, derived from them with a warning; else an error.
    window_s : float, optional
        Averaging window, in the time unit (s or beats). Default: one beat period when the beat
        frequency is known (sidecar ``beat_frequency_hz``; always for tracks in beats), else
        1/6 s; ``mode="opencasa"``: 4 frames.
    view_axis : {"x", "y", "z"} or 3-vector
        Microscope viewing direction for the 2D projection (default z: the lab xy plane).
    mode : {"default", "opencasa"}
        Parameter definitions (:mod:`spermtrack.casa.parameters`).
    thresholds : CasaThresholds or dict, optional
        Class thresholds; given, they replace the species preset's (and grade every species).
    species : str or SpeciesPreset, optional
        Species preset (:func:`spermtrack.species.get_species`) for the class criteria. Default:
        the sidecar's ``species``; none stated: human. A preset without a criterion (sea urchin:
        no grades, no hyperactivation) and a sidecar species without preset give classes None
        with the reason in ``casa_status``.
    n_jobs : int or None
        Worker processes (1: this process; 0 or None: all available cores; used from
        :data:`spermtrack.parallel.MIN_PARALLEL_ROWS` rows); the result does not depend on it.
    scheduler : None, "local", str or distributed.Client
        Run on a Dask cluster instead (:mod:`spermtrack.parallel`), partitioned by whole tracks.

    Returns
    -------
    pandas.DataFrame
        One row per track: ``track_id, casa_status, fps, window_s``; for P in VCL VSL VAP LIN
        STR WOB ALH_mean ALH_max BCF: ``P_3d, P_2d, P_dev`` (relative deviation (2D - 3D)/3D, NaN
        where the 3D value is 0 or unknown); ``grade_3d, grade_2d`` ("rapid", "slow",
        "non-progressive" or None), ``hyperactivated_3d, hyperactivated_2d`` and
        ``class_disagree`` (bool or None when a class is unknown). ``casa_status`` is "ok" or
        every reason a value is missing. ``casa_frames_used`` (positions used, 0 when not
        analysed), ``casa_frames_filled`` and ``casa_frames_rejected`` (of those, filled by the
        conditioning step; rejected frames it replaced; 0 without conditioning), ``motility``
        ("motile", "immotile", "drifting", "unknown": immotile and drifting cells are not
        graded) and ``species`` (the preset used). ``df.attrs``: ``units`` per column, ``fps_source``,
        ``mode``, ``view_axis``, ``thresholds``.

    Notes
    -----
    Classes use µm/s: dimensionless tracks are converted with the sidecar's
    ``flagellum_length_um`` and ``beat_frequency_hz`` (classes None and a status otherwise).
    A track that cannot be analysed (too short, NaN positions, sampling that does not match
    ``fps``) gets NaN values and its reason; it never stops the others.
    """
    if not isinstance(tracks, Tracks):
        tracks = Tracks(pd.DataFrame(tracks))
    if mode not in ("default", "opencasa"):
        raise ValueError(f"mode must be 'default' or 'opencasa', got {mode!r}")
    from ..conditioning import motility_state
    from ..species import get_species

    preset = get_species(species if species is not None else tracks.meta)
    th = CasaThresholds.from_any(thresholds) if thresholds is not None else preset.grades
    species_info = (preset.name, thresholds is not None or preset.hyperactivation, preset.status)
    fps, fps_source = resolve_fps(tracks, fps)
    if window_s is None:
        window_s = default_window_s(tracks, fps, mode)
    window_frames(window_s, fps, mode)  # a bad window fails once, before any track
    scales = _class_scales(tracks)
    if not isinstance(view_axis, str):
        view_axis = tuple(float(v) for v in np.asarray(view_axis, float).reshape(-1))
    project(np.zeros((1, 3)), view_axis)  # bad view_axis: fail once, before any track
    from ..parallel import map_partitions, parallel_worth_it

    if parallel_worth_it(tracks, n_jobs, scheduler):  # fps and window fixed here: the same for every part
        df = map_partitions(casa, tracks, n_jobs=n_jobs, scheduler=scheduler, fps=fps, window_s=window_s,
                            view_axis=view_axis, mode=mode, thresholds=thresholds, species=preset)
        df.attrs["fps_source"] = fps_source
        return df
    is_3d = tracks.is_3d
    motility = tracks.meta.get("motility")
    if not isinstance(motility, dict):
        states = motility_state(tracks)
        motility = dict(zip(states["track_id"], states["motility"]))
    rows = _all_tracks(tracks, is_3d, fps, float(window_s), view_axis, mode, scales, th, species_info, motility)
    df = pd.DataFrame(rows, columns=COLUMNS)
    for c in ["hyperactivated_3d", "hyperactivated_2d", "class_disagree"]:
        df[c] = df[c].astype("boolean")
    lu, tu = tracks.length_unit, tracks.time_unit
    units = {"fps": f"1/{tu}", "window_s": tu, "casa_frames_used": "1", "casa_frames_filled": "1",
             "casa_frames_rejected": "1"}
    for p in PARAMETERS:
        unit = {"VCL": f"{lu}/{tu}", "VSL": f"{lu}/{tu}", "VAP": f"{lu}/{tu}", "ALH_mean": lu,
                "ALH_max": lu, "BCF": f"1/{tu}"}.get(p, "1")
        units.update({f"{p}_3d": unit, f"{p}_2d": unit, f"{p}_dev": "1"})
    df.attrs.update(units=units, fps_source=fps_source, mode=mode,
                    view_axis=view_axis if isinstance(view_axis, str) else list(view_axis),
                    thresholds=None if th is None else th.to_dict(), species=preset.to_dict())
    return df
