"""``condition(tracks, settings)``: reject jump frames, fill short gaps, split at long ones.

Per track, on the frame grid ``frame = round(t * fps)``:

1. **reject** jump frames (:func:`~spermtrack.conditioning.detect.jump_frames`) and, where a
   centreline exists, late trace starts (:func:`~spermtrack.conditioning.detect.late_trace_starts`):
   the whole row (position and orientation) is set missing, and the frame's centreline is
   dropped. A late start is rejected, not re-anchored: re-anchoring would need the part of the
   flagellum the trace misses;
2. **gaps**: a frame is missing when it is absent from the table, has a NaN position or NaN
   head axis / quaternion, or was rejected. Runs of at most ``max_gap_frames`` missing frames
   between two good frames are filled -- positions by a cubic spline through the segment's
   good frames, quaternions by Slerp, the head axis (``e3``) along the great circle, ``e1``
   by Slerp of the full frame, re-orthogonalised to ``e3``; longer runs and large persistent
   displacements split the track; missing frames at either end are trimmed;
3. optional **low-pass** of the positions (``smooth_hz`` / ``smooth_beats``);
4. **motility**: every output track is classified (:func:`motility_state`).

Output track ids: an unsplit track keeps its id; the segments of a split track ``A`` are
``A/1``, ``A/2``, ... in time order. ``tracks.meta["conditioning"]`` holds the settings, and
per source track and per output segment the frame ranges and the frames rejected, filled and
trimmed. Every rejected, filled, trimmed or split frame is a :class:`~spermtrack.Problem`
(rows = frame numbers). A track that is already clean comes out identical.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ..orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, rotations_from_directors
from ..problems import Problem, format_rows
from ..tracks import Tracks
from .detect import jump_frames, late_trace_starts
from .fill import fill_axes, fill_positions, fill_rotations, lowpass
from .motility import motility_state
from .settings import ConditioningSettings

#: Largest |t * fps - frame| (in frames) accepted as "on the frame grid".
GRID_TOLERANCE = 0.05


@dataclass
class _Result:
    segments: list[pd.DataFrame] = field(default_factory=list)
    keep: list[np.ndarray] = field(default_factory=list)   # rows of the input kept as they are
    centreline: list[pd.DataFrame] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    record: dict = field(default_factory=dict)
    segment_records: dict = field(default_factory=dict)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the True runs of a boolean array (stop exclusive)."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _traces(cl: pd.DataFrame | None, frames: np.ndarray, fps: float) -> list | None:
    if cl is None or cl.empty:
        return None
    k = np.rint(cl["t"].to_numpy(float) * fps).astype(np.int64)
    by = {}
    order = np.lexsort((cl["s"].to_numpy(float), k))
    k, s, xyz = k[order], cl["s"].to_numpy(float)[order], cl[["x", "y", "z"]].to_numpy(float)[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], len(k)]):
        by[int(k[a])] = (s[a:b] - s[a], xyz[a:b])
    return [by.get(int(f)) for f in frames]


def _cutoff(settings: ConditioningSettings, beat_hz: float | None, tid: str) -> float | None:
    if settings.smooth_hz is not None:
        return float(settings.smooth_hz)
    if settings.smooth_beats is not None:
        if not beat_hz:
            raise ValueError(f"track {tid}: smooth_beats needs the beat frequency (beat_frequency_hz in the "
                             "metadata); give smooth_hz instead")
        return float(beat_hz) / float(settings.smooth_beats)
    return None


def _condition_one(tid: str, idx: np.ndarray, data: pd.DataFrame, arrays: dict[str, np.ndarray],
                   cl: pd.DataFrame | None, fps: float, kind, settings, file: str | None,
                   beat_hz: float | None) -> _Result:
    res = _Result()
    res.record = {"source_id": tid, "segments": []}
    pcols = [c for c in ("x", "y", "z") if c in data.columns]

    def get(cols: list[str]) -> np.ndarray:
        return np.column_stack([arrays[c][idx] for c in cols])

    prim = QUAT_COLUMNS if kind == "quaternion" else (E3_COLUMNS if kind in ("directors", "e3") else [])
    sec = E1_COLUMNS if kind == "directors" else []
    t = arrays["t"][idx]
    n = len(idx)
    kf = t * fps
    frames = np.rint(kf).astype(np.int64)

    def problem(kind_: str, msg: str, fr, severity="warning") -> None:
        res.problems.append(Problem.for_rows(kind_, msg + " (rows: frame numbers, t * fps)", fr, severity=severity,
                                             file=file, track_id=tid))

    def unchanged(reason: str | None = None) -> _Result:
        if reason:
            problem("not_conditioned", reason, [], severity="warning")
        res.keep.append(idx)
        if cl is not None:
            res.centreline.append(cl)
        res.record["segments"].append({"track_id": tid, "frames": f"{frames[0]}-{frames[-1]}" if len(frames) else "",
                                       "n_frames": n, "n_filled": 0, "n_rejected": 0})
        res.segment_records[tid] = {"source_id": tid, "frames_used": n, "frames_filled": 0,
                                    "frames_rejected": 0}
        return res

    if n < 2:
        return unchanged()
    if np.any(np.abs(kf - frames) > GRID_TOLERANCE) or np.any(np.diff(frames) <= 0):
        return unchanged(f"times are not on the frame grid of fps={fps:g} (or not increasing): not conditioned")
    pos = get(pcols)
    ok_pos = np.isfinite(pos).all(axis=1)
    ok_ori = np.isfinite(get(prim)).all(axis=1) if prim else np.ones(n, bool)

    # 1. rejections: jump frames first (never a reference for the trace-start test), then late starts
    jumps = np.zeros(n, bool)
    shifts = np.zeros(n, bool)
    if ok_pos.sum() >= 5:
        j, s = jump_frames(frames[ok_pos], pos[ok_pos], settings.jump_threshold, settings.max_jump_frames)
        jumps[np.flatnonzero(ok_pos)[j]] = True
        shifts[np.flatnonzero(ok_pos)[s]] = True
    late = np.zeros(n, bool)
    traces = _traces(cl, frames, fps)
    if traces is not None:
        heads = np.array([tr[1][0] if tr is not None else [np.nan] * 3 for tr in traces])
        late, start = late_trace_starts(heads, traces, settings.trace_start_tolerance_um, skip=jumps | shifts)
        jumps &= ~late
        shifts &= ~late
        if late.any():
            problem("late_trace_start", f"{int(late.sum())} frame(s) whose trace starts "
                    f"{np.nanmin(start[late]):.1f}-{np.nanmax(start[late]):.1f} um down the flagellum of the "
                    f"neighbouring frames (tolerance {settings.trace_start_tolerance_um:g} um): first point is not the "
                    "head; rejected", frames[late])
    if jumps.any():
        problem("jump_frame", f"{int(jumps.sum())} frame(s) off the path: a frame-to-frame step beyond "
                f"{settings.jump_threshold:g} robust SD and back; rejected", frames[jumps])
    if shifts.any():
        problem("split_at_jump", "large persistent displacement (a step beyond "
                f"{settings.jump_threshold:g} robust SD with no return): track split before these frames",
                frames[shifts])
    rejected = late | jumps
    if not rejected.any() and ok_pos.all() and ok_ori.all() and np.all(np.diff(frames) == 1) and (
            not sec or np.isfinite(get(sec)).all()) and _cutoff(settings, beat_hz, tid) is None:
        return unchanged()

    # 2. the frame grid
    rows = data.iloc[idx]
    f0 = int(frames[0])
    G = int(frames[-1]) - f0 + 1
    gi = frames - f0
    row_of = np.full(G, -1)
    keep = ~rejected
    row_of[gi[keep]] = np.flatnonzero(keep)
    P = np.full((G, len(pcols)), np.nan)
    P[gi[keep]] = pos[keep]
    Q = np.full((G, len(prim)), np.nan)
    if prim:
        Q[gi[keep]] = get(prim)[keep]
    E1 = np.full((G, 3), np.nan)
    if sec:
        E1[gi[keep]] = get(sec)[keep]
    good = np.isfinite(P).all(axis=1) & (np.isfinite(Q).all(axis=1) if prim else True)
    breaks = np.zeros(G, bool)          # a segment must start at these grid frames
    breaks[gi[shifts]] = True
    grid_frames = np.arange(G) + f0
    long_gap: list[tuple[int, int]] = []
    trimmed: list[int] = []
    for a, b in _runs(~good):
        if a == 0 or b == G:
            trimmed.extend(range(a, b))
        elif b - a > settings.max_gap_frames:
            long_gap.append((a, b))
    # segments: split at long gaps and before persistent shifts; each starts and ends on a good frame
    cut = ~good.copy()
    for a, b in _runs(~good):
        if not (a == 0 or b == G or (a, b) in long_gap):
            cut[a:b] = False
    segs = []
    for a, b in _runs(~cut):
        starts = [a] + [int(i) for i in np.flatnonzero(breaks[a:b]) + a if i > a]
        for s0, s1 in zip(starts, starts[1:] + [b]):
            g = np.flatnonzero(good[s0:s1]) + s0
            if len(g):
                segs.append((int(g[0]), int(g[-1]) + 1))
    if trimmed:
        problem("trimmed_edge", f"{len(trimmed)} missing or rejected frame(s) at the start or end of the track "
                "cannot be interpolated: left out", grid_frames[trimmed])
    for a, b in long_gap:
        problem("split_at_gap", f"gap of {b - a} frames (more than max_gap_frames={settings.max_gap_frames}): "
                "track split", grid_frames[a:b])
    cutoff = _cutoff(settings, beat_hz, tid)
    filled_all: list[int] = []
    dropped: list[int] = []
    out_segments = []
    for a, b in segs:
        if b - a < settings.min_segment_frames:
            dropped.extend(range(a, b))
            continue
        out_segments.append((a, b))
    if dropped:
        problem("short_segment", f"segment(s) shorter than min_segment_frames={settings.min_segment_frames} "
                "left out", grid_frames[dropped], severity="error")
    e1_unfilled: list[int] = []
    smooth_skipped = []
    for n, (a, b) in enumerate(out_segments, start=1):
        new_id = tid if len(out_segments) == 1 else f"{tid}/{n}"
        idx = np.arange(a, b)
        p, q, e1 = P[a:b].copy(), Q[a:b].copy(), E1[a:b].copy()
        okp = np.isfinite(p).all(axis=1)
        filled = ~okp.copy()
        p[~okp] = fill_positions(idx[okp], p[okp], idx[~okp])
        if prim:
            okq = np.isfinite(q).all(axis=1)
            filled |= ~okq
            if kind == "quaternion":
                from ..orientation import rotations_from_quaternions

                rot = rotations_from_quaternions(q[okq])
                q[~okq] = fill_rotations(idx[okq], rot, idx[~okq]).as_quat(scalar_first=True)
                # keep the sign continuous with the previous sample
                for i in np.flatnonzero(~okq):
                    if i > 0 and q[i] @ q[i - 1] < 0:
                        q[i] = -q[i]
            else:
                unit = q[okq] / np.linalg.norm(q[okq], axis=1, keepdims=True)
                q[~okq] = fill_axes(idx[okq], unit, idx[~okq])
        if sec:
            oke = np.isfinite(e1).all(axis=1)
            both = oke & np.isfinite(Q[a:b]).all(axis=1)
            fill_e1 = np.zeros(b - a, bool)
            for r0, r1 in _runs(~oke):
                if r0 > 0 and r1 < b - a and r1 - r0 <= settings.max_gap_frames and both[:r0].any() and both[r1:].any():
                    fill_e1[r0:r1] = True
                else:
                    e1_unfilled.extend(range(a + r0, a + r1))
            if fill_e1.any():
                kb = np.flatnonzero(both)
                rot = rotations_from_directors(Q[a:b][kb], e1[kb])
                cand = fill_rotations(idx[kb], rot, idx[fill_e1]).as_matrix()[:, :, 0]
                e3 = q[fill_e1] / np.linalg.norm(q[fill_e1], axis=1, keepdims=True)
                cand = cand - np.einsum("ij,ij->i", cand, e3)[:, None] * e3
                e1[fill_e1] = cand / np.linalg.norm(cand, axis=1, keepdims=True)
                filled |= fill_e1
        if cutoff is not None:
            sm = lowpass(p, cutoff, fps)
            if sm is None:
                smooth_skipped.append(new_id)
            else:
                p = sm
        src = row_of[a:b]
        has_row = src >= 0
        seg = rows.iloc[np.where(has_row, src, 0)].reset_index(drop=True)
        if (~has_row).any():
            other = [c for c in rows.columns if c not in ["track_id", "t", *pcols, *prim, *sec]]
            for c in other:
                if pd.api.types.is_numeric_dtype(seg[c]) and not pd.api.types.is_float_dtype(seg[c]):
                    seg[c] = seg[c].astype(float)
                seg.loc[~has_row, c] = np.nan
                if c == "frame":   # frame numbers of inserted rows: linear between the neighbours
                    v = seg[c].to_numpy(float)
                    ok = np.isfinite(v)
                    if ok.sum() >= 2:
                        seg[c] = np.interp(idx, idx[ok], v[ok])
                if not pd.api.types.is_numeric_dtype(seg[c]):
                    seg[c] = seg[c].ffill()
        seg["track_id"] = new_id
        seg["t"] = np.where(has_row, seg["t"].to_numpy(float), (idx + f0) / fps)
        seg[pcols] = p
        if prim:
            seg[prim] = q
        if sec:
            seg[sec] = e1
        res.segments.append(seg)
        n_rej = int(rejected[(gi >= a) & (gi < b)].sum())
        filled_all.extend((idx[filled] + f0).tolist())
        seg_frames = f"{a + f0}-{b - 1 + f0}"
        res.record["segments"].append({"track_id": new_id, "frames": seg_frames, "n_frames": b - a,
                                       "n_filled": int(filled.sum()), "n_rejected": n_rej})
        res.segment_records[new_id] = {"source_id": tid, "frames": seg_frames, "frames_used": b - a,
                                       "frames_filled": int(filled.sum()), "frames_rejected": n_rej}
        if cl is not None:
            ck = np.rint(cl["t"].to_numpy(float) * fps).astype(np.int64) - f0
            keep_frames = np.zeros(G, bool)
            keep_frames[gi[~rejected]] = True
            inside = (ck >= a) & (ck < b)
            inside &= keep_frames[np.clip(ck, 0, G - 1)]
            res.centreline.append(cl[inside].assign(track_id=new_id))
    if filled_all:
        problem("filled_gap", f"{len(filled_all)} frame(s) filled (gaps of at most "
                f"{settings.max_gap_frames} frames: positions by cubic spline, orientation by Slerp)", filled_all)
    if e1_unfilled:
        problem("e1_gap", f"{len(e1_unfilled)} frame(s) without xi1 in gaps too long or at an end: left without "
                "xi1 (the head axis is kept)", grid_frames[e1_unfilled], severity="info")
    if smooth_skipped:
        problem("not_smoothed", f"segment(s) {', '.join(smooth_skipped)} too short for the low-pass filter: "
                "not smoothed", [], severity="info")
    res.record.update({"frames": f"{frames[0]}-{frames[-1]}", "rejected_jump": format_rows(frames[jumps]),
                       "rejected_late_start": format_rows(frames[late]), "filled": format_rows(filled_all),
                       "trimmed": format_rows(grid_frames[trimmed]), "split_at_gap": [
                           format_rows(grid_frames[a:b]) for a, b in long_gap],
                       "split_at_jump": format_rows(frames[shifts]), "dropped": format_rows(grid_frames[dropped])})
    return res


def _fps(tracks: Tracks) -> float:
    if tracks.fps:
        return float(tracks.fps)
    per_track = [np.diff(r["t"].to_numpy(float)) for _, r in tracks if len(r) > 1]
    steps = np.concatenate(per_track) if per_track else np.array([])
    steps = steps[steps > 0]
    if not len(steps):
        raise ValueError(f"{tracks.meta.get('source_file') or 'track table'}: conditioning needs the frame rate "
                         "(fps in the metadata, or at least two samples per track)")
    return 1.0 / float(np.median(steps))


def condition(tracks: Tracks, settings: ConditioningSettings | dict | None = None) -> Tracks:
    """Condition every track: reject jump frames, fill short gaps, split at long gaps (module docs).

    Parameters
    ----------
    tracks : Tracks
        Canonical tracks (positions in the table's length unit, time in its time unit); with a
        ``centreline`` the trace-start check runs as well (tolerance in the length unit).
    settings : ConditioningSettings or dict, optional
        Default :class:`ConditioningSettings()`.

    Returns
    -------
    Tracks
        New tracks (the input is not modified): conditioned rows, the input's problems plus one
        per rejected / filled / trimmed / split set of frames, ``meta["conditioning"]``
        (settings, ``fps``, ``tracks`` per source track, ``segments`` per output track) and
        ``meta["motility"]`` (output track -> "motile" / "immotile" / "drifting" / "unknown").
    """
    if not isinstance(settings, ConditioningSettings):
        settings = ConditioningSettings.coerce(settings if settings is not None else True)
    assert settings is not None
    out = tracks.copy()
    if not settings.enabled:
        out.meta["conditioning"] = {"enabled": False}
        return out
    fps = _fps(tracks)
    kind = tracks.orientation_kind
    file = tracks.meta.get("source_file")
    beat_hz = tracks.beat_frequency
    cl = tracks.centreline
    cl_by = {str(k): g for k, g in cl.groupby("track_id", sort=False)} if cl is not None else {}
    parts, keep, cparts, problems = [], [], [], list(tracks.problems)
    src = tracks.data
    arrays = {c: src[c].to_numpy(float) for c in ["t", "x", "y", "z", *QUAT_COLUMNS, *E3_COLUMNS, *E1_COLUMNS]
              if c in src.columns}
    record: dict[str, Any] = {"enabled": True, "settings": settings.to_dict(), "fps": fps, "tracks": {}, "segments": {}}
    for tid, idx in src.groupby("track_id", sort=False).indices.items():
        r = _condition_one(str(tid), np.asarray(idx), src, arrays, cl_by.get(str(tid)), fps, kind, settings, file,
                           beat_hz)
        parts += r.segments
        keep += r.keep
        cparts += r.centreline
        problems += r.problems
        record["tracks"][str(tid)] = r.record
        record["segments"].update(r.segment_records)
    kept = src.iloc[np.concatenate(keep)] if keep else src.iloc[:0]
    data = pd.concat([kept, *parts], ignore_index=True) if parts else kept.reset_index(drop=True)
    for c in tracks.data.columns:
        if c in data.columns and data[c].dtype != tracks.data[c].dtype and c != "track_id":
            try:
                data[c] = data[c].astype(tracks.data[c].dtype)
            except (TypeError, ValueError):
                pass
    centreline = pd.concat(cparts, ignore_index=True) if cparts else (None if cl is None else cl.iloc[:0])
    out = Tracks(data, out.meta, problems, centreline)
    out.meta["conditioning"] = record
    if settings.detect_motility:
        states = motility_state(out)
        out.meta["motility"] = dict(zip(states["track_id"], states["motility"]))
        for _, s in states.iterrows():
            seg = record["segments"].get(s["track_id"])
            if seg is not None:
                seg["motility"] = s["motility"]
                seg["motility_reason"] = s["reason"]
    return out


def conditioning_counts(tracks: Tracks, track_id: str) -> dict[str, int]:
    """Frames used / filled / rejected for one output track; empty dict when not conditioned."""
    seg = tracks.meta.get("conditioning", {}).get("segments", {}).get(str(track_id))
    if not seg:
        return {}
    return {k: int(seg[k]) for k in ("frames_used", "frames_filled", "frames_rejected")}
