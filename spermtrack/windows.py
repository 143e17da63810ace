"""Time-resolved results: every track cut into windows of N beats, each analysed on its own.

:func:`split_windows` cuts each track at ``t0 + k N / f`` (``t0`` its first time, ``f`` its beat
frequency: given, from the sidecar, or estimated from the whole track) and returns the windows
as tracks of their own plus a table saying which window is which; :func:`analyze_windows`
runs :func:`spermtrack.analysis.analyze` on them and returns one row per track per window.

A window holds the samples with ``t_start <= t < t_end``; the last window of a track may be
shorter than N beats (``window_complete`` False). A track whose beat frequency is unknown is
not cut: it gets one row whose ``window_status`` says why.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from .tracks import Tracks

WINDOW_COLUMNS = ["track_id", "window", "t_start", "t_end", "window_beats", "window_complete", "window_n_samples",
                  "window_beat_frequency_hz", "window_beat_frequency_source", "window_status"]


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
        that was not cut). ``t_start``/``t_end`` in the track's time unit.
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
                         "window_beat_frequency_source": src, "window_track_id": "",
                         "window_status": "not split: no beat frequency (give one, or a longer track)"})
            continue
        span = n_beats / f
        t0, t_last = t[finite].min(), t[finite].max()
        steps = np.diff(np.sort(t[finite]))
        half_step = 0.5 * float(np.median(steps)) if len(steps) else 0.0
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
                         "window_beat_frequency_hz": f, "window_beat_frequency_source": src,
                         "window_track_id": wid if sel.sum() else "",
                         "window_status": "ok" if sel.sum() >= 2 else "too short: fewer than 2 samples in the window"})
            if sel.sum():
                pieces.append(g[sel].assign(track_id=wid))
    data = pd.concat(pieces, ignore_index=True) if pieces else tracks.data.iloc[:0]
    windows = Tracks(data, dict(tracks.meta))
    table = pd.DataFrame(rows, columns=WINDOW_COLUMNS + ["window_track_id"])
    return windows, table


def analyze_windows(tracks: Tracks, n_beats: float = 1.0, beat_frequency: float | dict | None = None,
                    progress: Callable[[int, int], None] | None = None,
                    stage: Callable[[str], None] | None = None, **analyze_kw) -> pd.DataFrame:
    """:func:`spermtrack.analysis.analyze` per window of ``n_beats`` beats: one row per track per window.

    The beat frequency of the whole track is given to each of its windows (one beat is too short
    to estimate it). Observables that need more beats than a window holds (psi needs two whole
    beats) have a status in that row; the speeds and CASA values are the window's own.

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
    units.update(window_units(tracks))
    out.attrs["units"] = units
    return out


def window_units(tracks: Tracks) -> dict:
    """Units of the window columns."""
    t = tracks.time_unit
    return {"t_start": t, "t_end": t, "window_beats": "beat", "window_beat_frequency_hz": "Hz" if t == "s" else "1/beat"}
