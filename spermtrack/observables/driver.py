"""Per-track driver: every orientation and path observable with bootstrap uncertainty and a status.

Tracks of equal length are stacked into batches ``(B, N, ...)`` and every step is an
array operation over the batch (no Python loop over samples); a track that cannot be
analysed gets its reason in ``status`` and never stops the others.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..orientation import (E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, orientation_kind, rotations_from_directors,
                           rotations_from_quaternions)
from .._isolation import batch_isolated, failure_status
from ..limits import positive_finite
from ..tracks import Tracks, track_row_starts
from . import batch as _batch_steps
from . import beat as _beat
from .batch import PSI
from .sampling import whole_beat_window

PATH = ["dT_rot_beats", "dT_rot_s", "dT_tra_beats", "dT_tra_s", "gamma_deg", "helix_radius",
        "average_path_radius", "wiggle_amplitude", "pitch", "progressive_speed", "kappa_swim", "path_torsion"]
COLUMNS = (["track_id", "status", "orientation", "n_samples", "duration", "fps", "beat_frequency_hz",
            "beat_frequency_source", "n_rotations", "nx", "ny", "nz"]
           + [f"{p}{s}" for p in PSI for s in ("", "_se", "_lo", "_hi")]
           + ["cov_psi1_psi2", "cov_psi1_psi3", "cov_psi2_psi3"]
           + [f"{p}{s}" for p in PATH for s in ("", "_se")])

MIN_SAMPLES = 16
#: Samples per array batch when ``batch_size`` is 0 (auto): the per-sample work arrays of a batch
#: then stay in the CPU cache (16 tracks of 2,000 frames), at most :data:`MAX_BATCH_TRACKS` tracks.
BATCH_SAMPLES = 32_768
MAX_BATCH_TRACKS = 64


@dataclass(frozen=True)
class Options:
    """Estimator settings (see :func:`estimate`)."""

    n_boot: int = 200
    ci: float = 0.9
    seed: int = 0
    min_samples_per_beat: float = 3.0
    max_bins: int = 48
    max_blocks: int = 40
    max_fine_bins: int = 1024
    gap_factor: float = 1.5
    batch_size: int = 0
    n_jobs: int = 1
    calibrated: bool = True


def column_units(length: str = "um", time: str = "s") -> dict[str, str]:
    """Unit of every output column for a track table in ``length`` / ``time`` units."""
    u = {"track_id": "", "status": "", "orientation": "", "n_samples": "", "duration": time,
         "fps": f"1/{time}", "beat_frequency_hz": "Hz", "beat_frequency_source": "", "n_rotations": "",
         "nx": "", "ny": "", "nz": ""}
    for p in PSI:
        for s in ("", "_se", "_lo", "_hi"):
            u[p + s] = "deg"
    for c in ("cov_psi1_psi2", "cov_psi1_psi3", "cov_psi2_psi3"):
        u[c] = "deg^2"
    per = {"dT_rot_beats": "beat", "dT_rot_s": "s", "dT_tra_beats": "beat", "dT_tra_s": "s", "gamma_deg": "deg",
           "helix_radius": length, "average_path_radius": length, "wiggle_amplitude": length, "pitch": length,
           "progressive_speed": f"{length}/{time}", "kappa_swim": f"1/{length}",
           "path_torsion": f"1/{length}"}
    for p, v in per.items():
        u[p] = u[p + "_se"] = v
    return u


# --------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------
def estimate(tracks: Tracks, beat_frequency: float | dict | pd.Series | None = None, n_boot: int = 200,
             ci: float = 0.9, seed: int = 0, progress=None, **options) -> pd.DataFrame:
    """Estimate the orientation and path observables of every track, with bootstrap uncertainties.

    Parameters
    ----------
    tracks : Tracks
        Canonical track table. Positions in ``tracks.meta["units"]["length"]`` (µm or L),
        time in ``["time"]`` (s or beat cycles). Orientation: quaternions, directors,
        or the head axis e3 only (then only psi3), or none (path observables only).
    beat_frequency : float, dict or Series, optional
        Beat frequency [Hz] for all tracks, or per ``track_id``. Default: the sidecar's
        ``beat_frequency_hz`` (1 per beat for dimensionless tracks), else estimated per
        track from the head's lateral oscillation (:mod:`spermtrack.observables.beat`).
    n_boot : int
        Bootstrap replicates (blocks of whole beats; see :mod:`.bootstrap`). 0 disables
        the uncertainties (NaN).
    ci : float
        Coverage of the ``_lo``/``_hi`` percentile intervals (default 90 %).
    seed : int
        Bootstrap seed; each track's draws depend only on ``seed`` and its id.
    progress : callable, optional
        Called as ``progress(n_tracks_done, n_tracks)`` after every batch.
    **options
        ``min_samples_per_beat`` (3), ``max_fine_bins`` (1024 beat-phase bins for the point
        estimates: one per sample phase), ``max_bins`` (48 bins inside bootstrap blocks), ``max_blocks``
        (40 bootstrap blocks), ``gap_factor`` (1.5: a time step longer than this times
        the median is a gap), ``batch_size`` (tracks per array batch; 0, the default: about
        :data:`BATCH_SAMPLES` samples, at most 64 tracks; the results do not depend on it), ``n_jobs``
        (1; worker processes over batches, 0 or None = all available cores), ``calibrated``
        (True: standard errors and intervals of psi and dT_rot include the bootstrap scale and
        the sampling error measured on simulated tracks, :mod:`spermtrack.observables.error_model`;
        False: the raw block bootstrap).

    Returns
    -------
    pandas.DataFrame
        One row per track (input order), columns :data:`COLUMNS` (docs/CONTRACTS.md);
        units in ``df.attrs["units"]``. ``status`` is ``"ok"`` or the reasons, separated
        by ``"; "``, why some estimates are missing (NaN). Conventions:

        * ``nx, ny, nz``: precession axis, signed along the mean progressive direction.
        * ``psi*_deg``: tilt angles with n re-oriented so that psi3 < 90°; the sign of
          psi1 − 90° depends on which way +xi1 points (lab data may not know it):
          ``abs(psi1_deg − 90)`` is the sign-free asymmetry magnitude.
        * ``dT_rot``/``dT_tra``: periods of the head-axis orbit and of the head's
          revolution about the central axis, in beats and seconds (``*_s`` NaN for
          dimensionless tracks); ``inf`` when there is no rotation.
        * ``gamma_deg``: angle between central axis and precession axis.
        * path columns: see :mod:`spermtrack.observables.path`.
    """
    opts = Options(n_boot=n_boot, ci=ci, seed=seed, **options)
    from ..parallel import map_partitions, parallel_worth_it

    if parallel_worth_it(tracks, opts.n_jobs):  # whole tracks per worker process: same rows as one process
        from functools import partial

        # each partition runs in one worker process (n_jobs=1 there); map_partitions takes the pool's n_jobs
        rest = {k: v for k, v in options.items() if k != "n_jobs"}
        return map_partitions(partial(estimate, n_jobs=1), tracks, n_jobs=opts.n_jobs, progress=progress,
                              beat_frequency=beat_frequency, n_boot=n_boot, ci=ci, seed=seed, **rest)
    data = tracks.data
    lu, tu = tracks.length_unit, tracks.time_unit
    kind = orientation_kind(data)
    n_rows = len(data)
    if n_rows == 0:
        out = pd.DataFrame(columns=COLUMNS)
        out.attrs["units"] = column_units(lu, tu)
        return out
    starts, ids = track_row_starts(data["track_id"])
    counts = np.diff(np.r_[starts, n_rows])

    t_all = data["t"].to_numpy(float)
    cols = [c for c in ("x", "y", "z") if c in data.columns]
    pos_all = data[cols].to_numpy(float)
    if pos_all.shape[1] == 2:
        pos_all = np.column_stack([pos_all, np.zeros(n_rows)])
    orient_all: tuple[str, np.ndarray] | tuple[str, np.ndarray, np.ndarray] | None = None
    if kind == "quaternion":
        orient_all = ("q", data[QUAT_COLUMNS].to_numpy(float))
    elif kind == "directors":
        orient_all = ("d", data[E3_COLUMNS].to_numpy(float), data[E1_COLUMNS].to_numpy(float))
    elif kind == "e3":
        orient_all = ("e3", data[E3_COLUMNS].to_numpy(float))

    f_track = _beat_per_track(ids, beat_frequency, tracks)
    planar_input = "z" not in data.columns

    work = []
    for N in np.unique(counts):
        members = np.flatnonzero(counts == N)
        size = opts.batch_size or int(np.clip(BATCH_SAMPLES // N, 1, MAX_BATCH_TRACKS))
        work += [members[c0:c0 + size] for c0 in range(0, len(members), size)]
    global _SHARED
    _SHARED = dict(ids=ids, starts=starts, t=t_all, pos=pos_all, orient=orient_all, f=f_track, tu=tu, opts=opts,
                   planar_input=planar_input)
    results: list[dict | None] = [None] * len(ids)
    n_done = 0
    try:
        for chunk in work:
            for i, r in zip(chunk, _run_chunk(chunk)):
                results[i] = r
            n_done += len(chunk)
            if progress is not None:
                progress(n_done, len(ids))
    finally:
        _SHARED = None
    out = pd.DataFrame(results, columns=COLUMNS)
    out["n_samples"] = out["n_samples"].astype(int)
    out.attrs["units"] = column_units(lu, tu)
    return out


def estimate_track(rows: pd.DataFrame, fps: float | None = None, beat_frequency: float | None = None,
                   units: dict | None = None, n_boot: int = 200, ci: float = 0.9, seed: int = 0,
                   **options) -> pd.Series:
    """Observables of one track (rows of a canonical table) as a Series (same fields as :func:`estimate`).

    ``units`` defaults to µm and s; ``beat_frequency`` [Hz] as in :func:`estimate`.
    """
    rows = rows.copy()
    if "track_id" not in rows.columns:
        rows["track_id"] = "track"
    meta: dict[str, Any] = {"units": units or {"length": "um", "time": "s"}}
    if fps is not None:
        meta["fps"] = fps
    tr = Tracks(rows, meta)
    df = estimate(tr, beat_frequency=beat_frequency, n_boot=n_boot, ci=ci, seed=seed, **options)
    s = df.iloc[0].copy()
    s.attrs["units"] = df.attrs["units"]
    return s


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
_SHARED: dict | None = None


def _run_chunk(chunk: np.ndarray) -> list[dict]:
    """Analyse one batch of equal-length tracks; a track that raises gets the error as its status."""
    return batch_isolated(_run_batch, chunk, _failed_row)


def _failed_row(i: int, exc: Exception) -> dict:
    sh = _SHARED
    assert sh is not None
    orient = sh["orient"]
    kind = "none" if orient is None else ("e3" if orient[0] == "e3" else "full")
    r = _empty_row(sh["ids"][i], kind, int(np.diff(np.r_[sh["starts"], len(sh["t"])])[i]))
    r["status"] = failure_status(exc)
    return r


def _run_batch(chunk: np.ndarray) -> list[dict]:
    """Analyse one batch of equal-length tracks (indices into the shared input arrays)."""
    sh = _SHARED
    assert sh is not None, "worker state not initialised"
    N = int(np.diff(np.r_[sh["starts"], len(sh["t"])])[chunk[0]])
    rows = sh["starts"][chunk][:, None] + np.arange(N)[None, :]
    from ..parallel import one_thread

    with one_thread(), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        axes = _axes(sh["orient"], rows)
        rows_out = _batch([sh["ids"][i] for i in chunk], sh["t"][rows], sh["pos"][rows], axes, sh["f"][chunk],
                          sh["tu"], sh["opts"])
    if sh["planar_input"]:
        for r in rows_out:
            note = "2D track (no z): path observables describe the xy projection"
            r["status"] = note if r["status"] == "ok" else r["status"] + "; " + note
    return rows_out


def _beat_per_track(ids, beat_frequency, tracks: Tracks) -> np.ndarray:
    f = np.full(len(ids), np.nan)
    if beat_frequency is None:
        known = tracks.beat_frequency
        if known is not None:
            f[:] = float(known)
    elif np.isscalar(beat_frequency):
        f[:] = positive_finite(beat_frequency, "beat_frequency")
    else:
        m = dict(beat_frequency)
        f = np.array([float(m.get(i, np.nan)) for i in ids])
    return f


def _axes(orient_all, rows: np.ndarray) -> np.ndarray | None:
    """Head axes (B, N, A, 3) of a batch: A = 3 (xi1, xi2, xi3) or 1 (xi3), or None."""
    if orient_all is None:
        return None
    B, N = rows.shape
    flat = rows.ravel()
    if orient_all[0] == "e3":
        e3 = orient_all[1][flat]
        with np.errstate(invalid="ignore", divide="ignore"):
            e3 = e3 / np.linalg.norm(e3, axis=1, keepdims=True)
        return e3.reshape(B, N, 1, 3)
    if orient_all[0] == "q":
        q = orient_all[1][flat]
        bad = ~np.isfinite(q).all(axis=1) | (np.linalg.norm(q, axis=1) == 0)
        q = np.where(bad[:, None], [1.0, 0, 0, 0], q)
        m = rotations_from_quaternions(q).as_matrix()
    else:
        e3, e1 = orient_all[1][flat], orient_all[2][flat]
        bad = ~(np.isfinite(e3).all(axis=1) & np.isfinite(e1).all(axis=1))
        m = rotations_from_directors(np.where(bad[:, None], [0, 0, 1.0], e3),
                                     np.where(bad[:, None], [1.0, 0, 0], e1)).as_matrix()
    m[bad] = np.nan
    return np.swapaxes(m, 1, 2).reshape(B, N, 3, 3)  # [..., a, :] = xi_a


def _ranges(idx: np.ndarray) -> str:
    from ..problems import format_rows

    s = format_rows(idx[:20])
    return s + ("..." if len(idx) > 20 else "")


def _empty_row(track_id: str, orientation: str, N: int) -> dict:
    r: dict[str, Any] = {c: np.nan for c in COLUMNS}
    r.update(track_id=track_id, status="", orientation=orientation, n_samples=N, beat_frequency_source="none")
    return r


def _batch(ids, t, P, axes, f_known, time_unit, opts: Options) -> list[dict]:
    """Checks, beat frequency and per-track statuses; the analysable tracks go to :func:`_analyse`."""
    B, N = t.shape
    orientation = "none" if axes is None else ("full" if axes.shape[2] == 3 else "e3")
    rows = [_empty_row(ids[b], orientation, N) for b in range(B)]
    reasons: list[list[str]] = [[] for _ in range(B)]
    fatal = np.zeros(B, bool)

    dt = np.diff(t, axis=1)
    med = np.median(dt, axis=1)
    fps = (N - 1) / (t[:, -1] - t[:, 0])  # uniform sampling (checked below): the mean rate is the most precise
    for b in range(B):
        rows[b]["duration"] = t[b, -1] - t[b, 0]
        rows[b]["fps"] = fps[b] if np.isfinite(fps[b]) and med[b] > 0 else np.nan
    if N < MIN_SAMPLES:
        for b in range(B):
            rows[b]["status"] = f"too short: {N} samples (need {MIN_SAMPLES})"
        return rows
    bad_pos = ~np.isfinite(P).all(axis=2) | ~np.isfinite(t)
    bad_ori = np.zeros_like(bad_pos) if axes is None else ~np.isfinite(axes).all(axis=(2, 3))
    for b in range(B):
        if bad_pos[b].any():
            fatal[b] = True
            reasons[b].append(f"non-finite time or position at samples {_ranges(np.flatnonzero(bad_pos[b]))}")
        if bad_ori[b].any():
            fatal[b] = True
            reasons[b].append(f"missing or invalid orientation at samples {_ranges(np.flatnonzero(bad_ori[b]))}")
        if not fatal[b]:
            if not (med[b] > 0) or (dt[b] <= 0).any():
                fatal[b] = True
                reasons[b].append("time not strictly increasing")
            else:
                long = np.flatnonzero(dt[b] > opts.gap_factor * med[b])
                short = np.flatnonzero(dt[b] < med[b] / opts.gap_factor)
                if len(long) or len(short):
                    fatal[b] = True
                    j = long[np.argmax(dt[b][long])] if len(long) else short[0]
                    reasons[b].append(f"gaps or uneven sampling: {len(long) + len(short)} time steps differ from the "
                                      f"median {med[b]:.4g} by more than x{opts.gap_factor} (e.g. {dt[b][j]:.4g} "
                                      f"after sample {j}); resample or split the track")

    # beat frequency: given/meta, else the spectral peak of the lateral oscillation
    f = f_known.astype(float).copy()
    for b in np.flatnonzero(~np.isnan(f) & ~(np.isfinite(f) & (f > 0)) & ~fatal).tolist():  # given, but unusable
        fatal[b] = True
        reasons[b].append(f"beat frequency {f[b]:g} is not a finite number > 0: give a positive beat_frequency")
    source = np.where(np.isfinite(f), "meta", "none").astype(object)
    need = ~np.isfinite(f) & ~fatal
    if need.any():
        sub = np.flatnonzero(need)
        v = np.diff(P[sub], axis=1)
        full = axes is not None and axes.shape[2] == 3
        if full:
            sig = np.einsum("bnai,bni->bna", axes[sub, :-1], v)  # body-frame velocity
        else:  # screw-invariant scalars: speed (+ axial speed and turning rate of e3)
            sig = [np.linalg.norm(v, axis=-1)]
            if axes is not None:
                e3 = axes[sub, :, 0]
                sig += [(v * e3[:, :-1]).sum(-1), np.linalg.norm(np.diff(e3, axis=1), axis=-1)]
            sig = np.stack(sig, axis=-1)
        # relative size of the oscillation: a uniform helix has none (round-off only)
        osc = sig.std(axis=1).sum(-1) / (np.linalg.norm(sig.mean(axis=1), axis=-1) + sig.std(axis=1).sum(-1) + 1e-300)
        if not full:
            sig = sig / np.maximum(sig.std(axis=1, keepdims=True), 1e-300)
        f_est, prom = _beat.spectral_peak_frequency(sig, fps[sub], subharmonic=None if full else 0.1)
        for k, b in enumerate(sub.tolist()):
            if np.isfinite(f_est[k]) and prom[k] > 5 and osc[k] > 1e-6:
                f[b], source[b] = f_est[k], "estimated"
            else:
                fatal[b] = True
                reasons[b].append("no beat frequency: no clear spectral peak in the head's lateral oscillation; "
                                  "give beat_frequency")
    spb = fps / f
    for b in range(B):
        rows[b]["beat_frequency_source"] = source[b]
        rows[b]["beat_frequency_hz"] = f[b] if (time_unit == "s" and np.isfinite(f[b])) else np.nan
        if not fatal[b] and spb[b] < opts.min_samples_per_beat:
            fatal[b] = True
            reasons[b].append(f"too few samples per beat ({spb[b]:.3g} < {opts.min_samples_per_beat:g}): "
                              "raise the frame rate")
    K, _ = whole_beat_window(N, np.where(np.isfinite(spb), spb, 1.0))
    for b in range(B):
        if not fatal[b] and K[b] < 2:
            fatal[b] = True
            reasons[b].append(f"too short: {K[b]} whole beats (need 2)")

    keep = np.flatnonzero(~fatal)
    if len(keep):
        res = _analyse([ids[b] for b in keep], t[keep], P[keep], None if axes is None else axes[keep],
                       f[keep], fps[keep], spb[keep], time_unit, opts)
        for k, b in enumerate(keep.tolist()):
            rows[b].update(res["values"][k])
            reasons[b].extend(res["reasons"][k])
    for b in range(B):
        rows[b]["status"] = "; ".join(reasons[b]) if reasons[b] else "ok"
    return rows


def _analyse(ids, t, P, axes, f, fps, spb, time_unit, opts: Options) -> dict:
    """All estimates for a batch of clean, uniformly sampled tracks with a known beat frequency."""
    g = _batch_steps.setup(ids, t, P, axes, f, fps, spb, time_unit, opts)
    _batch_steps.path_observables(g, *_batch_steps.orientation(g))
    return {"values": g.vals, "reasons": g.reasons}
