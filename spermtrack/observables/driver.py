"""Per-track driver: every SPEC s4 observable with bootstrap uncertainty and a status.

Tracks of equal length are stacked into batches ``(B, N, ...)`` and every step is an
array operation over the batch (no Python loop over samples); a track that cannot be
analysed gets its reason in ``status`` and never stops the others.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from ..orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, orientation_kind, rotations_from_directors, rotations_from_quaternions
from ..tracks import Tracks
from . import beat as _beat
from . import path as _path
from . import precession as _prec
from .bootstrap import block_weights, contract, summarize
from .sampling import (beat_blocks, block_sums, grouped_sum, phase_bins, shifted,
                       whole_beat_window)

PSI = ["psi1_deg", "psi2_deg", "psi3_deg"]
PATH = ["dT_rot_beats", "dT_rot_s", "dT_tra_beats", "dT_tra_s", "gamma_deg", "helix_radius",
        "average_path_radius", "wiggle_amplitude", "pitch", "progressive_speed", "kappa_swim"]
COLUMNS = (["track_id", "status", "orientation", "n_samples", "duration", "fps", "beat_frequency_hz",
            "beat_frequency_source", "n_rotations", "nx", "ny", "nz"]
           + [f"{p}{s}" for p in PSI for s in ("", "_se", "_lo", "_hi")]
           + ["cov_psi1_psi2", "cov_psi1_psi3", "cov_psi2_psi3"]
           + [f"{p}{s}" for p in PATH for s in ("", "_se")])

MIN_SAMPLES = 16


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
    batch_size: int = 64
    n_jobs: int = 1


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
           "progressive_speed": f"{length}/{time}", "kappa_swim": f"1/{length}"}
    for p, v in per.items():
        u[p] = u[p + "_se"] = v
    return u


# --------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------
def estimate(tracks: Tracks, beat_frequency: float | dict | pd.Series | None = None, n_boot: int = 200,
             ci: float = 0.9, seed: int = 0, progress=None, **options) -> pd.DataFrame:
    """Estimate the SPEC s4 observables of every track, with bootstrap uncertainties.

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
        the median is a gap), ``batch_size`` (64 tracks per array batch), ``n_jobs``
        (1; worker processes over batches, 0 or None = all available cores).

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
    data = tracks.data
    lu, tu = tracks.length_unit, tracks.time_unit
    kind = orientation_kind(data)
    tid = data["track_id"].to_numpy()
    n_rows = len(tid)
    if n_rows == 0:
        out = pd.DataFrame(columns=COLUMNS)
        out.attrs["units"] = column_units(lu, tu)
        return out
    starts = np.flatnonzero(np.r_[True, tid[1:] != tid[:-1]])
    counts = np.diff(np.r_[starts, n_rows])
    ids = [str(tid[s]) for s in starts]

    t_all = data["t"].to_numpy(float)
    cols = [c for c in ("x", "y", "z") if c in data.columns]
    pos_all = data[cols].to_numpy(float)
    if pos_all.shape[1] == 2:
        pos_all = np.column_stack([pos_all, np.zeros(n_rows)])
    orient_all = None
    if kind == "quaternion":
        orient_all = ("q", data[QUAT_COLUMNS].to_numpy(float))
    elif kind == "directors":
        orient_all = ("d", data[E3_COLUMNS].to_numpy(float), data[E1_COLUMNS].to_numpy(float))
    elif kind == "e3":
        orient_all = ("e3", data[E3_COLUMNS].to_numpy(float))

    f_track = _beat_per_track(ids, beat_frequency, tracks)

    work = []
    for N in np.unique(counts):
        members = np.flatnonzero(counts == N)
        work += [members[c0:c0 + opts.batch_size] for c0 in range(0, len(members), opts.batch_size)]
    global _SHARED
    _SHARED = dict(ids=ids, starts=starts, t=t_all, pos=pos_all, orient=orient_all, f=f_track, tu=tu, opts=opts)
    results: list[dict | None] = [None] * len(ids)
    n_done = 0
    try:
        n_jobs = _n_jobs(opts.n_jobs, len(work))
        if n_jobs > 1:
            import multiprocessing as mp

            # fork: the workers share the input arrays copy-on-write; only results travel back
            with mp.get_context("fork").Pool(n_jobs) as pool:
                done = pool.imap(_run_chunk, work, chunksize=1)
                for chunk, res in zip(work, done):
                    for i, r in zip(chunk, res):
                        results[i] = r
                    n_done += len(chunk)
                    if progress is not None:
                        progress(n_done, len(ids))
        else:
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
    meta = {"units": units or {"length": "um", "time": "s"}}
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


def _n_jobs(n_jobs: int | None, n_work: int) -> int:
    import os

    if n_jobs is None or n_jobs <= 0:
        n_jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(int(n_jobs), n_work))


def _run_chunk(chunk: np.ndarray) -> list[dict]:
    """Analyse one batch of equal-length tracks (indices into the shared input arrays)."""
    sh = _SHARED
    N = int(np.diff(np.r_[sh["starts"], len(sh["t"])])[chunk[0]])
    rows = sh["starts"][chunk][:, None] + np.arange(N)[None, :]
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        axes = _axes(sh["orient"], rows)
        return _batch([sh["ids"][i] for i in chunk], sh["t"][rows], sh["pos"][rows], axes, sh["f"][chunk],
                      sh["tu"], sh["opts"])


def _beat_per_track(ids, beat_frequency, tracks: Tracks) -> np.ndarray:
    f = np.full(len(ids), np.nan)
    if beat_frequency is None:
        known = tracks.beat_frequency
        if known is not None:
            f[:] = float(known)
    elif np.isscalar(beat_frequency):
        f[:] = float(beat_frequency)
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
    r = {c: np.nan for c in COLUMNS}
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
    source = np.where(np.isfinite(f), "meta", "none").astype(object)
    need = ~np.isfinite(f) & ~fatal
    if need.any():
        sub = np.flatnonzero(need)
        v = np.diff(P[sub], axis=1)
        if axes is not None and axes.shape[2] == 3:
            v = np.einsum("bnai,bni->bna", axes[sub, :-1], v)  # body-frame velocity: exactly beat-periodic
        f_est, prom = _beat.spectral_peak_frequency(v, fps[sub])
        # relative size of the oscillation: a uniform helix has none (round-off only)
        osc = v.std(axis=1).sum(-1) / (np.linalg.norm(v.mean(axis=1), axis=-1) + v.std(axis=1).sum(-1) + 1e-300)
        for k, b in enumerate(sub):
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
        for k, b in enumerate(keep):
            rows[b].update(res["values"][k])
            reasons[b].extend(res["reasons"][k])
    for b in range(B):
        rows[b]["status"] = "; ".join(reasons[b]) if reasons[b] else "ok"
    return rows


def _analyse(ids, t, P, axes, f, fps, spb, time_unit, opts: Options) -> dict:
    """All estimates for a batch of clean, uniformly sampled tracks with a known beat frequency."""
    B, N, _ = P.shape
    R = opts.n_boot
    K, J = whole_beat_window(N, spb)
    # beat-phase bins: fine (one per sample phase, up to max_fine_bins) for the point estimates,
    # coarse (<= max_bins) inside the bootstrap blocks, for the spread only
    fbins, nbf = phase_bins(N, spb, opts.max_fine_bins)
    NBF = int(nbf.max())
    nbc = np.minimum(nbf, opts.max_bins)
    NB = int(nbc.max())
    bins = fbins * nbc[:, None] // nbf[:, None]
    blk, n_blocks, edges = beat_blocks(N, spb, K, opts.max_blocks)
    KB = int(n_blocks.max())
    Wb = block_weights(n_blocks, R, KB, ids, opts.seed) if R > 0 else np.zeros((B, 0, KB))
    bi = np.arange(B)
    reasons: list[list[str]] = [[] for _ in range(B)]
    vals: list[dict] = [dict() for _ in range(B)]
    beats_total = (t[:, -1] - t[:, 0]) * f  # track duration in beats
    to_s = (1.0 / f) if time_unit == "s" else np.full(B, np.nan)  # seconds per beat
    nan = np.full(B, np.nan)

    win = blk >= 0
    nwin = win.sum(1)
    Pc = P - P[:, :1]  # translation invariance and numerical conditioning
    Pc = Pc - (Pc * win[..., None]).sum(1, keepdims=True) / nwin[:, None, None]
    prog = Pc[bi, J] - Pc[:, 0]  # advance over the whole beats: the mean progressive direction
    cell = np.where(win, blk * NB + bins, -1)  # (block, bin) of every sample
    ones = np.ones((B, N, 1))
    bc_blk = grouped_sum(ones, cell, KB * NB).reshape(B, KB, NB)  # samples per (block, coarse bin)
    fcell = np.where(win, fbins, -1)
    fcount = grouped_sum(ones, fcell, NBF)[..., 0]  # samples per fine bin

    # ---------------- orientation: precession axis, roll, psi ----------------------
    rotates = np.zeros(B, bool)
    m = np.ones(B, int)
    n_prog = np.full((B, 3), np.nan)
    theta = np.zeros(B)  # roll per beat [rad], signed about n_prog
    theta_r = np.full((B, R), np.nan)
    n_r_prog = np.full((B, R, 3), np.nan)
    if axes is not None:
        A = axes.shape[2]
        # stage 1: one-beat lag -> folded roll angle -> the best number of whole beats m
        L1 = np.maximum(np.rint(spb).astype(int), 1)
        later, valid = shifted(axes, L1)
        use = valid & win
        npair = np.maximum(use.sum(1), 1)
        if A == 3:
            tr1 = (((later - axes) ** 2).sum((2, 3)) * use).sum(1)
            sin2 = np.full(B, 2.0)
        else:
            S1 = _prec.scatter(_prec.lagged_differences(axes, L1, win)).sum(1)
            n1, _ = _prec.axis_from_scatter(S1)
            tr1 = np.trace(S1, axis1=1, axis2=2)
            c3 = (np.matmul(axes[:, :, 0], n1[:, :, None])[..., 0] * win).sum(1) / nwin
            sin2 = 1 - c3**2
        del later
        phi1 = _prec.fold_angle(tr1 / npair, sin2)
        m = _prec.best_lag_beats(phi1, K // 2)
        # stage 2: scatter at lag m beats, per bootstrap block
        L = np.rint(m * spb).astype(int)
        dlag = _prec.lagged_differences(axes, L, win)
        S = _prec.scatter(dlag).sum(1)
        evals, evecs = np.linalg.eigh(S)
        n, eig = evecs[:, :, 0], evals
        npair = np.maximum(np.minimum(N - L, J), 1)
        rotates = (eig[:, 1] > 3 * eig[:, 0]) & (eig[:, 1] / npair > 1e-10)
        sgn = np.sign(np.einsum("bi,bi->b", n, prog))
        sgn = np.where(sgn == 0, 1, sgn)
        n_prog = n * sgn[:, None]
        # components of every axis on (u, w, n_prog): tilt and azimuth about n
        comp = _prec.components(axes, n_prog)  # (B, N, A, 3)
        sinpsi = np.sqrt(np.clip(1 - comp[..., 2] ** 2, 0, 1)).mean(1)  # (B, A)
        a_star = np.argmax(sinpsi, axis=1)
        ca = comp[bi, :, a_star]  # (B, N, 3)
        az = np.unwrap(np.arctan2(ca[..., 1], ca[..., 0]), axis=1)
        # roll per beat: azimuth change over lagged pairs of many whole beats (exact for a
        # steady swimmer), averaged over pair starts, per bootstrap block
        m2 = np.maximum(K // 2, 1)
        L2 = np.rint(m2 * spb).astype(int)
        az_l, ok2 = shifted(az[..., None], L2)
        droll = np.where(ok2 & win, az_l[..., 0] - az, 0.0)
        roll_blk = block_sums(np.stack([droll, (ok2 & win).astype(float)], -1), edges)
        theta = roll_blk[..., 0].sum(1) / np.maximum(roll_blk[..., 1].sum(1), 1) / m2
        if R:
            theta_r = contract(Wb, roll_blk[..., 0]) / contract(Wb, roll_blk[..., 1]) / m2[:, None]
        # psi: beat-phase bins; noise shrinkage measured in the co-rotating frame
        flip = np.sign((comp[:, :, -1, 2] * win).sum(1))
        flip = np.where(flip == 0, 1, flip)
        n_psi = n_prog * flip[:, None]
        cs = _prec.corotating_bin_sums(comp, theta / spb, fcell, NBF)
        shrink = _prec.shrinkage(cs, fcount)
        fs = grouped_sum(axes.reshape(B, N, A * 3), fcell, NBF).reshape(B, NBF, A, 3)
        psi = _prec.tilt_angles(fs, fcount, n_psi, shrink)
        if R:
            # spread of n: per-sample influences (noise of xi.n = residual from its bin mean)
            mu = np.einsum("bkai,bi->bka", fs, n_prog) / np.maximum(fcount, 1)[..., None]
            resid = comp[..., 2] - mu[bi[:, None], np.where(win, fbins, 0)]
            resid[~win] = 0.0
            g = _prec.axis_influence(dlag, L, evecs, evals, resid * sgn[:, None, None])  # noise along n itself
            G_blk = block_sums(g, edges)
            n_r = n[:, None, :] + contract(Wb - 1.0, G_blk)
            n_r /= np.linalg.norm(n_r, axis=-1, keepdims=True)
            n_r = n_r * np.sign(np.einsum("bri,bi->br", n_r, n_psi))[..., None]
            bs_blk = grouped_sum(axes.reshape(B, N, A * 3), cell, KB * NB).reshape(B, KB, NB, A, 3)
            psi_r = _prec.tilt_angles(contract(Wb, bs_blk), contract(Wb, bc_blk), n_r, shrink[:, None, :])
            n_r_prog = n_r * flip[:, None, None]
        else:
            psi_r = np.full((B, 0, A), np.nan)
        n_rot = np.abs(theta) * beats_total / (2 * np.pi)
        names = PSI if A == 3 else ["psi3_deg"]
        stats = {name: summarize(psi[:, a], psi_r[:, :, a], opts.ci, n_blocks) if R else (nan,) * 3
                 for a, name in enumerate(names)}
        dT = 360.0 / np.degrees(np.abs(theta))
        dT_se = summarize(dT, 360.0 / np.degrees(np.abs(theta_r)), opts.ci, n_blocks)[0] if R else nan
        if A == 3 and R:
            cv = np.full((B, 3), np.nan)
            for q, (i, k) in enumerate([(0, 1), (0, 2), (1, 2)]):
                xi = psi_r[:, :, i] - np.nanmean(psi_r[:, :, i], axis=1, keepdims=True)
                xk = psi_r[:, :, k] - np.nanmean(psi_r[:, :, k], axis=1, keepdims=True)
                cv[:, q] = np.nanmean(xi * xk, axis=1) * R / max(R - 1, 1) * n_blocks / np.maximum(n_blocks - 1, 1)
        for b in range(B):
            v = vals[b]
            if not rotates[b]:
                reasons[b].append("no rotation detected (planar beat?): precession axis and psi undefined")
                v.update(n_rotations=0.0, dT_rot_beats=np.inf, dT_rot_s=np.inf if time_unit == "s" else np.nan)
                theta[b] = 0.0
                continue
            v.update(nx=n_prog[b, 0], ny=n_prog[b, 1], nz=n_prog[b, 2], n_rotations=n_rot[b],
                     dT_rot_beats=dT[b], dT_rot_beats_se=dT_se[b], dT_rot_s=dT[b] * to_s[b],
                     dT_rot_s_se=dT_se[b] * to_s[b])
            if A == 1:
                reasons[b].append("only e3 known: psi3 only (psi1, psi2 need the full orientation)")
            if n_rot[b] < 1:
                reasons[b].append(f"fewer than one rotation ({n_rot[b]:.2f}): psi not estimated")
                continue
            for name in names:
                se, lo, hi = stats[name]
                a = names.index(name)
                v.update({name: psi[b, a], name + "_se": se[b], name + "_lo": lo[b], name + "_hi": hi[b]})
            if A == 3 and R:
                v.update(cov_psi1_psi2=cv[b, 0], cov_psi1_psi3=cv[b, 1], cov_psi2_psi3=cv[b, 2])
    else:
        for b in range(B):
            reasons[b].append("no orientation columns: precession axis, psi and dT_rot not estimated")

    # ---------------- path: screw fit, central axis, helix ------------------------
    Lp = np.rint(m * spb).astype(int)
    own = ~rotates  # tracks whose screw lag comes from the path itself
    if own.any():
        L1 = np.maximum(np.rint(spb).astype(int), 1)
        c1 = _path.lagged_pair_sums(Pc, L1, win, edges[:, [0, -1]])
        R1, t1 = _path.kabsch(*(c[:, 0] for c in c1))
        _, ang1, _, _, _ = _path.screw(R1, t1)
        m_pos = _prec.best_lag_beats(np.abs(ang1), K // 2)
        m = np.where(own, m_pos, m)
        Lp = np.where(own, np.rint(m_pos * spb).astype(int), Lp)
    cnt, sx, sy, sxy = _path.lagged_pair_sums(Pc, Lp, win, edges)
    Rg, tg = _path.kabsch(cnt.sum(1), sx.sum(1), sy.sum(1), sxy.sum(1))
    a, phi, adv, point, straight = _path.screw(Rg, tg)
    centroid = (Pc * win[..., None]).sum(1) / nwin[:, None]
    point = np.where(straight[:, None], centroid, point)
    # continuous revolution per beat: the Kabsch angle fixes it modulo 2 pi / m; the branch
    # comes from the head roll (same screw) or from the unwrapped azimuth of the path
    rho_ref = theta * np.sign(np.einsum("bi,bi->b", np.where(rotates[:, None], n_prog, a), a))
    # the head centre follows the slow branch: the roll wrapped into (-180, 180] deg per beat
    if own.any():
        cp = _prec.components(Pc - point[:, None, :], a)
        az_path = np.unwrap(np.arctan2(cp[..., 1], cp[..., 0]), axis=1)
        rho_ref = np.where(own, (az_path[bi, J] - az_path[:, 0]) / K, rho_ref)
    rho_ref = np.remainder(rho_ref + np.pi, 2 * np.pi) - np.pi
    kbr = np.rint((rho_ref * m - phi) / (2 * np.pi))
    rho = np.where(straight, 0.0, (phi + 2 * np.pi * kbr) / m)
    speed = adv / (Lp / fps)
    with np.errstate(divide="ignore", invalid="ignore"):
        dT_tra = np.where(rho == 0, np.inf, 2 * np.pi / np.abs(rho))
        pitch = np.where(rho == 0, np.inf, adv / m * 2 * np.pi / np.abs(rho))
    gamma = np.degrees(np.arccos(np.clip(np.einsum("bi,bi->b", a, n_prog), -1, 1)))

    # the head path seen from the frame that follows the average path (the screw flow turning
    # by the wrapped roll rho and advancing adv/m per beat) is beat-periodic: its mean is the
    # wiggle centre (average path), its phase-bin means minus that mean the wiggle
    phase = np.arange(N)[None, :] / spb[:, None]  # beats since the first sample
    cp = _prec.components(Pc - point[:, None, :], a)
    z = (cp[..., 0] + 1j * cp[..., 1]) * np.exp(-1j * rho[:, None] * phase)
    h = np.stack([z.real, z.imag, cp[..., 2] - (adv / m)[:, None] * phase], -1)  # (B, N, 3)
    d_axis = np.hypot(cp[..., 0], cp[..., 1])
    stats = np.concatenate([d_axis[..., None], h], -1)  # (B, N, 4)
    fst = grouped_sum(stats, fcell, NBF)
    cst = grouped_sum(stats, cell, KB * NB).reshape(B, KB, NB, 4)

    def radii(st, count):
        """Helix radius (max of bin-mean axis distance), wiggle amplitude and average-path radius."""
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = st / count[..., None]
            hbar = st[..., 1:].sum(-2) / count.sum(-1)[..., None]
            env = np.nanmax(np.where(count > 0, mean[..., 0], np.nan), axis=-1)
            wig = np.linalg.norm(mean[..., 1:] - hbar[..., None, :], axis=-1)
            wig = np.nanmax(np.where(count > 0, wig, np.nan), axis=-1)
        return env, wig, np.hypot(hbar[..., 0], hbar[..., 1])

    helix_r, wiggle, avg_r = radii(fst, fcount)
    kappa = _path.swim_curvature(avg_r, pitch, straight)
    path_pts = dict(dT_tra_beats=dT_tra, dT_tra_s=dT_tra * to_s, gamma_deg=gamma, helix_radius=helix_r,
                    average_path_radius=avg_r, wiggle_amplitude=wiggle, pitch=pitch, progressive_speed=speed,
                    kappa_swim=kappa)
    path_se = {k: nan for k in path_pts}
    if R:
        Rg_r, tg_r = _path.kabsch(contract(Wb, cnt), contract(Wb, sx), contract(Wb, sy), contract(Wb, sxy))
        a_r, phi_r, adv_r, _, _ = _path.screw(Rg_r, tg_r)
        s_al = np.sign(np.einsum("bri,bi->br", a_r, a))
        phi_r = phi_r * s_al
        rho_r = np.where(straight[:, None], 0.0, (phi_r + 2 * np.pi * kbr[:, None]) / m[:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            dT_tra_r = np.where(rho_r == 0, np.inf, 2 * np.pi / np.abs(rho_r))
            pitch_r = np.where(rho_r == 0, np.inf, adv_r / m[:, None] * 2 * np.pi / np.abs(rho_r))
        speed_r = adv_r / (Lp / fps)[:, None]
        gamma_r = np.degrees(np.arccos(np.clip(np.einsum("bri,bri->br", a_r * s_al[..., None], n_r_prog), -1, 1)))
        h_r, w_r, r_r = radii(contract(Wb, cst), contract(Wb, bc_blk))
        reps = dict(dT_tra_beats=dT_tra_r, dT_tra_s=dT_tra_r * to_s[:, None], gamma_deg=gamma_r, helix_radius=h_r,
                    average_path_radius=r_r, wiggle_amplitude=w_r, pitch=pitch_r, progressive_speed=speed_r,
                    kappa_swim=_path.swim_curvature(r_r, pitch_r, straight[:, None]))
        for k in path_pts:
            path_se[k] = summarize(path_pts[k], reps[k], opts.ci, n_blocks)[0]
    for b in range(B):
        for k in path_pts:
            vals[b][k] = path_pts[k][b]
            vals[b][k + "_se"] = path_se[k][b]
        if not rotates[b]:
            vals[b]["gamma_deg"] = vals[b]["gamma_deg_se"] = np.nan
    return {"values": vals, "reasons": reasons}
