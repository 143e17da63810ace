"""Time-resolved results: every track cut into windows of N beats, each analysed on its own.

Cut positions. :func:`split_windows` cuts each track at ``t0 + k N / f`` (``t0`` its first
time, ``f`` the *whole track's* beat frequency: given, from the sidecar, or estimated from the
whole track), so the windows of a track are contiguous, do not overlap and are the same for
every observable. A window holds the samples with ``t_start <= t < t_end``; the last window of
a track may be shorter than N beats (``window_complete`` False). A track whose beat frequency is
unknown is not cut: it gets one row whose ``window_status`` says why.

Each window's own beat frequency. :func:`window_beat_frequencies` measures the beat inside
each window as the slope of the beat phase over the window's samples: the phase of the
body-frame tangent angle of the centreline (SpermQ-MF imports; the signal of
:func:`spermtrack.beat.per_beat`), else of the head velocity in the body frame (tracks with an
orientation), each band-passed to 0.5 f .. 1.5 f. A phase slope needs no whole number of beats,
so a one-beat window has its own frequency. Tracks with positions only (the lab-frame lateral
motion of a rolling cell is at f +- f_roll, not f) keep the whole track's frequency, said in
``window_beat_frequency_source``. :func:`analyze_windows` analyses every window with its own
frequency where it was measured.

psi in a window. The tilt angles psi need two whole beats of samples plus the closing sample
and at least 16 samples (:mod:`spermtrack.observables`): a window of N beats at ``spb`` samples
per beat resolves psi when ``N >= max(2 + 1/spb, 16/spb)`` (:func:`psi_min_window_beats`), so
``--window-beats 3`` is the smallest whole number at 16 or more samples per beat (2 beats hold
one sample short of two whole beats; ``--per-beat`` never resolves psi). A window too short for
psi has a status starting ``too short for psi`` that gives the N it would need; its speeds,
CASA values and beat frequency are still the window's own.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from .tracks import Tracks

WINDOW_COLUMNS = ["track_id", "window", "t_start", "t_end", "window_beats", "window_complete", "window_n_samples",
                  "window_beat_frequency_hz", "window_beat_frequency_source", "track_beat_frequency_hz",
                  "track_beat_frequency_source", "psi_min_window_beats", "window_status"]

#: Fewest samples with a finite phase a window's own beat frequency is fitted to.
MIN_PHASE_SAMPLES = 4


def psi_min_window_beats(samples_per_beat: float) -> float:
    """Shortest window [beats] in which psi can be resolved at ``samples_per_beat`` samples per beat.

    psi needs ``K >= 2`` whole beats (``K = floor((n - 1) / spb)`` for ``n`` samples) and
    ``n >= 16`` samples (:data:`spermtrack.observables.driver.MIN_SAMPLES`); a window of N beats
    holds ``n = N spb`` samples, so ``N >= max(2 + 1/spb, 16/spb)``.
    """
    from .observables.driver import MIN_SAMPLES

    spb = float(samples_per_beat)
    if not (np.isfinite(spb) and spb > 0):
        return float("nan")
    return max(2.0 + 1.0 / spb, MIN_SAMPLES / spb)


def track_beat_frequencies(tracks: Tracks, beat_frequency: float | dict | None = None) -> pd.DataFrame:
    """Beat frequency of every track, in cycles per time unit (Hz, or 1 per beat).

    Parameters
    ----------
    tracks : Tracks
    beat_frequency : float or dict, optional
        Hz for all tracks or per track id; default: the sidecar's, else estimated from the whole
        track by :func:`spermtrack.observables.estimate` (no bootstrap).

    Returns
    -------
    pandas.DataFrame
        ``track_id, beat_frequency, source`` (``"given"``, ``"sidecar"``, ``"estimated"`` or
        ``"none"``, NaN frequency).
    """
    ids = tracks.track_ids
    f = pd.Series(np.nan, index=ids, dtype=float)
    source = pd.Series("none", index=ids, dtype=object)
    if isinstance(beat_frequency, dict):
        for k, v in beat_frequency.items():
            if k in f.index:
                f[k], source[k] = float(v), "given"
    elif beat_frequency is not None:
        f[:], source[:] = float(beat_frequency), "given"
    elif tracks.beat_frequency is not None:
        f[:], source[:] = float(tracks.beat_frequency), "sidecar"
    todo = [i for i in ids if not (np.isfinite(f[i]) and f[i] > 0)]
    if todo:
        from .observables import estimate

        est = estimate(tracks.subset(todo), n_boot=0).set_index("track_id")
        per_unit = est["beat_frequency_hz"] if tracks.time_unit == "s" else pd.Series(1.0, index=est.index)
        for i in todo:
            v = float(per_unit.get(i, np.nan))
            if np.isfinite(v) and v > 0:
                f[i], source[i] = v, "estimated"
            else:
                f[i], source[i] = np.nan, "none"
    return pd.DataFrame({"track_id": ids, "beat_frequency": f.to_numpy(), "source": source.to_numpy()})


def split_windows(tracks: Tracks, n_beats: float = 1.0,
                  beat_frequency: float | dict | None = None) -> tuple[Tracks, pd.DataFrame]:
    """Cut every track into windows of ``n_beats`` beats.

    Parameters
    ----------
    tracks : Tracks
        Canonical tracks (time in s, or in beats for dimensionless simulations).
    n_beats : float
        Window length in beats (> 0).
    beat_frequency : float or dict, optional
        See :func:`track_beat_frequencies`.

    Returns
    -------
    windows : Tracks
        One track per window (ids are internal; use the table to map them back), same metadata.
    table : pandas.DataFrame
        :data:`WINDOW_COLUMNS` plus ``window_track_id`` (the id in ``windows``; empty for a track
        that was not cut). ``t_start``/``t_end`` in the track's time unit;
        ``track_beat_frequency_hz`` the frequency the cut used; ``window_beat_frequency_hz`` is
        that frequency too (source ``"track (...)"``) until :func:`window_beat_frequencies`
        measures the window's own; ``psi_min_window_beats`` see :func:`psi_min_window_beats`.
    """
    if not (np.isfinite(n_beats) and n_beats > 0):
        raise ValueError(f"n_beats must be a positive finite number, got {n_beats}")
    ft = track_beat_frequencies(tracks, beat_frequency)
    freq = dict(zip(ft["track_id"], ft["beat_frequency"].astype(float)))
    fsrc = dict(zip(ft["track_id"], ft["source"].astype(str)))
    rows, pieces = [], []
    for tid, g in tracks.data.groupby("track_id", sort=False):
        f, src = freq[tid], fsrc[tid]
        t = g["t"].to_numpy(dtype=float)
        finite = np.isfinite(t)
        if not (np.isfinite(f) and f > 0) or not finite.any():
            rows.append({"track_id": tid, "window": 0, "t_start": np.nanmin(t) if finite.any() else np.nan,
                         "t_end": np.nanmax(t) if finite.any() else np.nan, "window_beats": np.nan,
                         "window_complete": False, "window_n_samples": len(g), "window_beat_frequency_hz": np.nan,
                         "window_beat_frequency_source": "none", "track_beat_frequency_hz": np.nan,
                         "track_beat_frequency_source": src, "psi_min_window_beats": np.nan, "window_track_id": "",
                         "window_status": "not split: no beat frequency (give one, or a longer track)"})
            continue
        span = n_beats / f
        t0, t_last = t[finite].min(), t[finite].max()
        steps = np.diff(np.sort(t[finite]))
        half_step = 0.5 * float(np.median(steps)) if len(steps) else 0.0
        n_min = psi_min_window_beats(1.0 / (f * 2 * half_step)) if half_step > 0 else np.nan
        # the sample at the very end of the last whole window belongs to it (no 1-sample window)
        n_win = max(1, int(np.ceil((t_last - t0 - half_step) / span)))
        k = np.minimum(np.floor((t - t0) / span), n_win - 1)
        for w in range(n_win):
            sel = finite & (k == w)
            start, end = t0 + w * span, t0 + (w + 1) * span
            wid = f"{tid}\x1f{w}"
            complete = bool(t_last >= end - half_step)
            rows.append({"track_id": tid, "window": w, "t_start": start, "t_end": end,
                         "window_beats": n_beats if complete else (min(t_last, end) - start) * f,
                         "window_complete": complete, "window_n_samples": int(sel.sum()),
                         "window_beat_frequency_hz": f, "window_beat_frequency_source": f"track ({src})",
                         "track_beat_frequency_hz": f, "track_beat_frequency_source": src,
                         "psi_min_window_beats": n_min, "window_track_id": wid if sel.sum() else "",
                         "window_status": "ok" if sel.sum() >= 2 else "too short: fewer than 2 samples in the window"})
            if sel.sum():
                pieces.append(g[sel].assign(track_id=wid))
    data = pd.concat(pieces, ignore_index=True) if pieces else tracks.data.iloc[:0]
    windows = Tracks(data, dict(tracks.meta))
    table = pd.DataFrame(rows, columns=WINDOW_COLUMNS + ["window_track_id"])
    return windows, table


def _phase_slope(t: np.ndarray, phase: np.ndarray, t0: float, t1: float) -> float:
    """|d phase / dt| / 2 pi over the samples with ``t0 <= t < t1`` (NaN with too few)."""
    m = (t >= t0) & (t < t1) & np.isfinite(phase)
    if m.sum() < MIN_PHASE_SAMPLES:
        return float("nan")
    return float(abs(np.polyfit(t[m], phase[m], 1)[0]) / (2 * np.pi))


def _centreline_phase(tracks: Tracks, track_id: str, f: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Times and unwrapped body-frame beat phase of a track's centreline (None without one)."""
    from .beat.analysis import beat_phase, cell_state

    if tracks.centreline is None or tracks.centreline.empty or track_id not in set(tracks.centreline["track_id"]):
        return None
    try:
        st = cell_state(tracks, track_id)
    except ValueError:
        return None
    if not st.signal_cols:
        return None
    # the signal spermtrack.beat.per_beat cuts its beats with: tangent angle at the middle signal arc
    return st.t, beat_phase(st.shape["tangent_angle"][:, st.signal_cols[len(st.signal_cols) // 2]], st.fps, f)


def _head_phase(rows: pd.DataFrame, f: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Times and unwrapped beat phase of the head velocity in the body frame (None without an orientation).

    Of the three body-frame velocity components, the one with the most power in 0.5 f .. 1.5 f.
    """
    from .beat.analysis import beat_phase
    from .orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, orientation_kind, track_rotations

    rows = rows.sort_values("t")
    kind = orientation_kind(rows)
    if kind not in ("quaternion", "directors"):
        return None
    t = rows["t"].to_numpy(float)
    pos = Tracks.positions(rows)
    ocols = list(QUAT_COLUMNS) if kind == "quaternion" else [*E3_COLUMNS, *E1_COLUMNS]
    v = np.gradient(pos, t, axis=0)
    # rows with a velocity and an orientation (a missing one is bridged by the phase's gap filling)
    good = np.isfinite(t) & np.isfinite(v).all(axis=1) & np.isfinite(rows[ocols].to_numpy(float)).all(axis=1)
    if good.sum() < 2 * MIN_PHASE_SAMPLES:
        return None
    try:
        rot = track_rotations(rows[good])
    except ValueError:  # e.g. a zero quaternion
        return None
    if rot is None:
        return None
    dt = float(np.median(np.diff(t[np.isfinite(t)])))
    if not dt > 0:
        return None
    body = np.full_like(v, np.nan)
    body[good] = rot.inv().apply(v[good])
    fps = 1.0 / dt
    best, power = None, -1.0
    for k in range(3):
        x = body[:, k]
        if not np.isfinite(x).sum() > 2 * MIN_PHASE_SAMPLES:
            continue
        xf = np.where(np.isfinite(x), x - np.nanmean(x), 0.0)
        freq = np.fft.rfftfreq(len(xf), dt)
        band = (freq >= 0.5 * f) & (freq <= 1.5 * f)
        pk = float((np.abs(np.fft.rfft(xf))[band] ** 2).sum())
        if pk > power:
            best, power = k, pk
    if best is None or not power > 0:
        return None
    phase = beat_phase(body[:, best], fps, f)
    phase[~good] = np.nan  # the slope is fitted to measured samples only
    return t, phase


def window_beat_frequencies(tracks: Tracks, table: pd.DataFrame) -> pd.DataFrame:
    """Each window's own beat frequency, from the slope of the beat phase over its samples.

    Parameters
    ----------
    tracks : Tracks
        The tracks that were cut (with their centreline, if any).
    table : pandas.DataFrame
        :func:`split_windows`'s table.

    Returns
    -------
    pandas.DataFrame
        ``table`` with ``window_beat_frequency_hz`` [Hz, or 1/beat] and
        ``window_beat_frequency_source`` replaced where the window's own was measured:
        ``"centreline phase"`` (body-frame tangent angle), ``"head phase"`` (body-frame head
        velocity). Elsewhere they stay the whole track's, source ``"track (given|sidecar|
        estimated)"``. A measured value outside 0.5 f .. 1.5 f (the phase band) is not used.
    """
    out = table.copy()
    for tid, rows in out.groupby("track_id", sort=False):
        f = float(rows["track_beat_frequency_hz"].iloc[0])
        if not (np.isfinite(f) and f > 0):
            continue
        found, source = _centreline_phase(tracks, str(tid), f), "centreline phase"
        if found is None:
            found, source = _head_phase(tracks.track(str(tid)), f), "head phase"
        if found is None:
            continue
        t, phase = found
        for i, r in rows.iterrows():
            fw = _phase_slope(t, phase, float(r["t_start"]), float(r["t_end"]))
            if np.isfinite(fw) and 0.5 * f < fw < 1.5 * f:
                out.at[i, "window_beat_frequency_hz"] = fw
                out.at[i, "window_beat_frequency_source"] = source
    return out


def _psi_status(table: pd.DataFrame) -> pd.Series:
    """The row status, led by why psi is not resolved where the window is too short for it."""
    status = table["status"].astype(object) if "status" in table else pd.Series("", index=table.index, dtype=object)
    out = status.copy()
    for i, r in table.iterrows():
        st, n_min = r.get("status"), float(r.get("psi_min_window_beats", np.nan))
        if not isinstance(st, str) or not st.startswith("too short") or not np.isfinite(n_min):
            continue
        n = r["window_beats"]
        out.at[i] = (f"too short for psi: this window holds {n:.3g} beats, psi needs >= {n_min:.3g} (two whole beats "
                     f"and 16 samples; --window-beats {int(np.ceil(n_min - 1e-9))} or more); {st}")
    return out


def analyze_windows(tracks: Tracks, n_beats: float = 1.0, beat_frequency: float | dict | None = None,
                    progress: Callable[[int, int], None] | None = None,
                    stage: Callable[[str], None] | None = None, **analyze_kw) -> pd.DataFrame:
    """:func:`spermtrack.analysis.analyze` per window of ``n_beats`` beats: one row per track per window.

    Each window is analysed with its own beat frequency where :func:`window_beat_frequencies`
    measured it (centreline or head beat phase), else with the whole track's. A window too short
    for psi (:func:`psi_min_window_beats`) has a status starting ``too short for psi`` that gives
    the window length psi needs; the speeds and CASA values are the window's own.

    Returns
    -------
    pandas.DataFrame
        :data:`WINDOW_COLUMNS`, then the columns of :func:`~spermtrack.analysis.analyze` (its
        ``track_id`` replaced by the track's own); units in ``attrs["units"]``.
    """
    from .analysis import analyze

    if stage:
        stage("beat windows")
    windows, table = split_windows(tracks, n_beats, beat_frequency)
    table = window_beat_frequencies(tracks, table)
    ids = [w for w in table["window_track_id"] if w]
    if not ids:
        out = table.drop(columns="window_track_id")
        out.attrs["units"] = window_units(tracks)
        return out
    per_window = dict(zip(table["window_track_id"], table["window_beat_frequency_hz"]))
    beat = {w: float(per_window[w]) for w in ids}
    res = analyze(windows.subset(ids), beat_frequency=beat if tracks.time_unit == "s" else None,
                  progress=progress, stage=stage, **analyze_kw)
    units = dict(res.attrs.get("units", {}))
    res = res.rename(columns={"track_id": "window_track_id"})
    out = table.merge(res, on="window_track_id", how="left").drop(columns="window_track_id")
    if "status" in out:
        out["status"] = _psi_status(out)
    units.update(window_units(tracks))
    out.attrs["units"] = units
    return out


def window_units(tracks: Tracks) -> dict:
    """Units of the window columns."""
    t = tracks.time_unit
    f = "Hz" if t == "s" else "1/beat"
    return {"t_start": t, "t_end": t, "window_beats": "beat", "window_beat_frequency_hz": f,
            "track_beat_frequency_hz": f, "psi_min_window_beats": "beat"}
