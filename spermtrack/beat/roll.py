"""Roll of the cell from the per-frame body frame: the beat plane's rotation about xi3.

Two estimates are combined:

* continuous: the body-frame rotation between consecutive frames, R_i^-1 R_{i+1}, has a
  component about xi3; summed over the track it is the beat plane's unwrapped roll angle,
  whose least-squares slope (one offset per run of frames without a gap longer than
  ``max_gap_frames``) is the roll rate. It follows any roll rate that stays below half a turn
  per frame;
* one-beat map: for a steady swimmer the rigid motion over one beat period T is the same
  rotation G at every phase (R(t + T) = G R(t)); the estimated frame differs from the head's by
  a beat-periodic tilt, which cancels in R(t + T) R(t)^-1. The mean of these rotations gives G;
  its angle is the roll per beat (modulo 360 deg) about its axis -- the precession axis of the
  path, oriented along the mean xi3.

The one-beat map is exact for a steady swimmer but only known modulo a full turn; the branch
closest to the continuous estimate is reported. Positive roll is right-handed about the axis.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def frame_rotations(e3: np.ndarray, e1: np.ndarray) -> tuple[Rotation | None, np.ndarray]:
    """Body -> lab rotations of the frames where both directors exist, and their frame indices."""
    ok = np.flatnonzero(np.isfinite(e3).all(axis=1) & np.isfinite(e1).all(axis=1))
    if len(ok) == 0:
        return None, ok
    e2 = np.cross(e3[ok], e1[ok])
    return Rotation.from_matrix(np.stack([e1[ok], e2, e3[ok]], axis=2)), ok


def continuous_roll(rot: Rotation, frames: np.ndarray, fps: float, max_gap_frames: int = 3) -> dict:
    """Unwrapped roll angle about xi3 and its rate (see module). ``frames`` (N,) integer frame indices."""
    out = {"roll_angle_rad": np.full(len(frames), np.nan), "rate_hz": np.nan, "se_hz": np.nan}
    if len(frames) < 3:
        return out
    step = (rot[:-1].inv() * rot[1:]).as_rotvec()[:, 2]
    gap = np.diff(frames)
    seg = np.concatenate([[0], np.cumsum(gap > max_gap_frames)])
    inc = np.where(gap > max_gap_frames, 0.0, step)
    angle = np.concatenate([[0.0], np.cumsum(inc)])
    for g in np.unique(seg):  # each run starts at 0
        m = seg == g
        angle[m] -= angle[m][0]
    out["roll_angle_rad"] = angle
    t = frames / fps
    X = np.column_stack([t] + [(seg == g).astype(float) for g in np.unique(seg)])
    if len(t) <= X.shape[1] + 1:
        return out
    coef, res, *_ = np.linalg.lstsq(X, angle, rcond=None)
    out["rate_hz"] = float(coef[0] / (2 * np.pi))
    resid = angle - X @ coef
    cov = np.linalg.pinv(X.T @ X) * (resid @ resid) / max(len(t) - X.shape[1], 1)
    out["se_hz"] = float(np.sqrt(max(cov[0, 0], 0)) / (2 * np.pi))
    return out


def one_beat_map(rot: Rotation, frames: np.ndarray, fps: float, beat_hz: float) -> dict:
    """Mean one-beat rotation G = R(t + T) R(t)^-1 (see module): its axis and signed angle [deg].

    Frames within a run without gaps are interpolated on SO(3) (Slerp) at t + T.
    """
    out = {"axis": np.full(3, np.nan), "angle_deg": np.nan, "spread_deg": np.nan, "n_pairs": 0}
    if not (np.isfinite(beat_hz) and beat_hz > 0) or len(frames) < 4:
        return out
    t = frames / fps
    T = 1.0 / beat_hz
    slerp = Slerp(t, rot)
    contiguous = np.concatenate([[True], np.diff(frames) == 1])
    target = t + T
    ok = target <= t[-1]
    if ok.sum() < 2:
        return out
    # only pairs whose interpolation interval holds no gap
    j = np.searchsorted(t, target[ok], side="right")
    j = np.clip(j, 1, len(t) - 1)
    pair_ok = contiguous[j] | np.isclose(t[j - 1], target[ok])
    src = np.flatnonzero(ok)[pair_ok]
    if len(src) < 2:
        return out
    Q = slerp(target[src]) * rot[src].inv()
    G = Q.mean()
    spread = (Q * G.inv()).magnitude()
    rv = G.as_rotvec()
    angle = float(np.linalg.norm(rv))
    mean_e3 = rot[src].apply([0.0, 0.0, 1.0]).mean(axis=0)
    axis = rv / angle if angle > 0 else mean_e3 / np.linalg.norm(mean_e3)
    sign = 1.0
    if axis @ mean_e3 < 0:
        axis, sign = -axis, -1.0
    out.update(axis=axis, angle_deg=sign * np.degrees(angle), spread_deg=float(np.degrees(np.median(spread))),
               n_pairs=int(len(src)))
    return out


def roll_estimate(e3: np.ndarray, e1: np.ndarray, fps: float, beat_hz: float, max_gap_frames: int = 3) -> dict:
    """Roll frequency [Hz] and roll per beat [deg] of one track's per-frame directors (F, 3).

    Returns ``roll_hz`` (signed, right-handed about the precession axis), ``roll_per_beat_deg``,
    ``roll_hz_continuous`` and its standard error ``roll_se_hz``, ``roll_map_deg`` (one-beat map,
    wrapped), ``precession_axis`` (3,), ``map_spread_deg`` (median deviation of the per-phase maps
    from their mean: 0 for a steady swimmer) and ``roll_method``.
    """
    rot, frames = frame_rotations(e3, e1)
    out: dict[str, Any] = {"roll_hz": np.nan, "roll_per_beat_deg": np.nan, "roll_hz_continuous": np.nan, "roll_se_hz": np.nan,
           "roll_map_deg": np.nan, "precession_axis": np.full(3, np.nan), "map_spread_deg": np.nan,
           "roll_method": "none"}
    if rot is None or len(frames) < 3:
        return out
    cont = continuous_roll(rot, frames, fps, max_gap_frames)
    out["roll_hz_continuous"], out["roll_se_hz"] = cont["rate_hz"], cont["se_hz"]
    out["roll_hz"], out["roll_method"] = cont["rate_hz"], "continuous"
    if np.isfinite(beat_hz) and beat_hz > 0:
        out["roll_per_beat_deg"] = 360.0 * cont["rate_hz"] / beat_hz
        m = one_beat_map(rot, frames, fps, beat_hz)
        out["roll_map_deg"], out["precession_axis"], out["map_spread_deg"] = (m["angle_deg"], m["axis"],
                                                                             m["spread_deg"])
        if np.isfinite(m["angle_deg"]) and np.isfinite(out["roll_per_beat_deg"]):
            turns = np.round((out["roll_per_beat_deg"] - m["angle_deg"]) / 360.0)
            per_beat = m["angle_deg"] + 360.0 * turns
            out["roll_per_beat_deg"] = float(per_beat)
            out["roll_hz"] = float(per_beat / 360.0 * beat_hz)
            out["roll_method"] = "one-beat map"
    return out
