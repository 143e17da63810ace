"""Geometric features of a swimming path, for the path-mode rules and classifier.

Every feature is computed per track from the head positions (orientation, when present,
adds one informational column). Time is measured in beats, lengths relative to the
beat-scale wiggle amplitude, angles about the path's own axis: the features do not change
under rotation, translation or time shift of a track, nor (within the limits below) with the
frame rate or the unit of length.

Pipeline for one track (``tau`` = time in beats, from the beat frequency):

1. low-pass at 6 beat harmonics and resample with a cubic spline at ``S = 24`` samples per
   beat (frame-rate independence);
2. screw fit: the rigid motion ``G`` with ``p(tau + 1) ~ G p(tau)`` (least-squares
   superposition, ``Rotation.align_vectors``), written as a roll ``theta`` per beat about the
   **central axis** ``n`` through ``c`` plus an advance ``h`` per beat along it (a rotation
   below five standard errors of the fit counts as none: ``n`` is then the direction of
   travel);
3. co-rotating frame ``q(tau) = R_n(-theta tau)(p - c) - h tau n`` (periodic for an ideal
   screw-periodic swimmer); its one-beat running mean is the **average path** ``a`` and
   ``w = q - a`` the **wiggle**;
4. the wiggle covariance ``C_w`` (eigenvalues ``l1 >= l2 >= l3``, major axis ``e``); the
   ribbon plane is spanned by ``e`` and the average path's tangent ``T``, with normal
   ``m = e x T``.

Features (columns of :func:`path_features`):

``roll_deg_per_beat``
    ``|theta|``, the rotation angle of ``G`` per beat (degrees, in [0, 180]; positions alone
    alias faster rolls): how fast the path -- and its wiggle (ribbon) plane -- turns about
    the central axis.
``roll_significance``
    ``|theta|`` over its standard error (misfit of the superposition
    over the RMS lever arm about the rotation axis and the square root
    of the number of independent samples), capped at 1e6; below 5 the
    roll is not resolved.
``ribbon_twist_deg_per_beat``
    ``|theta| sin(angle(m, n))``: turning of the ribbon-plane normal
    per beat (0 when the ribbon lies in the plane of a circle).
``screw_wiggle_amplitude``
    ``A_w = sqrt(2 l1)``: beat-scale wiggle amplitude (length unit).
``screw_average_path_radius``
    median ``|a_perp|``: radius of the average path about the axis.
``avg_radius_ratio``
    ``screw_average_path_radius / A_w``: global revolution (> 1: the
    average path winds round the axis farther than the wiggle reaches).
``advance_ratio``
    ``h / A_w``: advance along the axis per beat, in wiggle amplitudes.
``pitch_angle_deg``
    ``atan2(h, R_avg |theta|)``: pitch angle of the average path, the
    angle between its tangent and the plane normal to the axis (90: it
    runs along the axis, or no rotation is resolved; 0: it closes on a
    circle).
``wiggle_ellipticity``
    ``sqrt(l2 / l1)``: 0 for a flat ribbon, 1 for a circular wiggle.
``wiggle_nonplanarity``
    ``sqrt(l3 / l1)``.
``path_planarity``
    ``sqrt(k3 / k2)`` of the whole resampled path's covariance
    (``k1 >= k2 >= k3``): 0 for a path in one plane.
``centre_pass_fraction``
    fraction of beats in which the path projected on the plane normal
    to the axis comes within ``0.5 A_w`` of the axis (star-like
    strokes through the middle).
``loop_rate``
    small self-intersecting loops of the projected path per beat:
    closed within 1.5 beats, area >= ``0.1 A_w^2``, never nearer than
    ``0.5 A_w`` to the axis (loops riding on a revolution).
``screw_residual_ratio``
    RMS misfit of ``p(tau + 1) ~ G p(tau)`` over ``A_w``: how
    regular the path is from beat to beat (noise, drift).
``head_roll_deg_per_beat``
    rotation angle of the mean of ``R(tau + 1) R(tau)^-1`` (head
    orientation; NaN without full orientation). Informational.

Limits: at least :data:`MIN_BEATS` beats and :data:`MIN_SAMPLES_PER_BEAT` samples per beat
(below that the wiggle is not resolved; such tracks get a ``feature_status`` reason and NaN
features). Positions need z (3D).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from .._isolation import failure_status
from ..orientation import (E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, orientation_kind, rotations_from_directors,
                           rotations_from_quaternions)
from ..tracks import Tracks, track_row_starts
from . import _geometry as geo
from ._loops import centre_pass_fraction, local_loops

#: Resampling of every track before the features are computed.
SAMPLES_PER_BEAT = 24
#: Shortest track that gets features (beats).
MIN_BEATS = 4.0
#: Coarsest sampling that resolves the wiggle (input samples per beat).
MIN_SAMPLES_PER_BEAT = 4.0
#: Loop and centre-pass geometry, in wiggle amplitudes.
CENTRE_RADIUS = 0.5
LOOP_MIN_AREA = 0.1
LOOP_MAX_GAP_BEATS = 1.5

#: Features the rules and the classifier use (all dimensionless).
MODEL_FEATURES = [
    "roll_deg_per_beat", "roll_significance", "ribbon_twist_deg_per_beat", "avg_radius_ratio", "advance_ratio",
    "pitch_angle_deg", "wiggle_ellipticity", "wiggle_nonplanarity", "path_planarity",
    "centre_pass_fraction", "loop_rate", "screw_residual_ratio",
]
#: Other feature columns (lengths in the track's unit; axis in lab coordinates).
INFO_FEATURES = ["screw_wiggle_amplitude", "screw_average_path_radius", "advance_per_beat", "handedness",
                 "head_roll_deg_per_beat", "axis_x", "axis_y", "axis_z"]
COUNT_COLUMNS = ["n_samples", "n_beats", "samples_per_beat", "beat_frequency_hz", "beat_frequency_source"]
FEATURE_COLUMNS = ["track_id", "feature_status", *COUNT_COLUMNS, *MODEL_FEATURES, *INFO_FEATURES]


def estimate_beat_frequency(t: np.ndarray, p: np.ndarray, rotations=None) -> float:
    """Beat frequency (per time unit) of a track from spectral peaks of its head motion.

    Uses the observables' peak finder (:func:`spermtrack.observables.beat.spectral_peak_frequency`,
    above three cycles per track) on the path resampled at its median sampling interval:

    * orientation known: the head velocity in the body frame (exactly beat-periodic);
    * positions only: the head speed is exactly beat-periodic, but its strongest line may be a
      harmonic (a symmetric beat modulates the speed twice per beat), while the lab-frame
      velocity's line is at the beat frequency shifted by up to the roll rate. The estimate is
      the speed line divided by the harmonic number that brings it closest to the velocity line.

    NaN when there is no clear peak (prominence < 5) or no oscillation (a uniform helix).
    """
    from ..observables.beat import spectral_peak_frequency

    dt = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    pu = np.column_stack([np.interp(tu, t, p[:, k]) for k in range(3)])
    v = np.diff(pu, axis=0) / dt  # (one-sided end differences would fake an oscillation)
    fps = np.array([1.0 / dt])

    def peak(sig):
        osc = sig.std(axis=0).sum() / (np.linalg.norm(sig.mean(axis=0)) + sig.std(axis=0).sum() + 1e-300)
        f, prominence = spectral_peak_frequency(sig[None], fps, min_cycles=3.0)
        return float(f[0]) if np.isfinite(f[0]) and prominence[0] > 5 and osc > 1e-6 else np.nan

    if rotations is not None:
        from scipy.spatial.transform import Slerp

        return peak(Slerp(t, rotations)(np.clip(tu[:-1], t[0], t[-1])).apply(v, inverse=True))
    f_speed, f_vel = peak(np.linalg.norm(v, axis=1)[:, None]), peak(v)
    if not np.isfinite(f_speed) or not np.isfinite(f_vel):  # no speed oscillation: no beat seen
        return f_speed
    return f_speed / max(1, round(f_speed / f_vel))


def features_ok(features: pd.DataFrame) -> np.ndarray:
    """Rows of a feature table whose features were computed (``feature_status`` "ok" or "ok; note")."""
    return np.array([s == "ok" or s.startswith("ok;") for s in features["feature_status"].astype(str)], dtype=bool)


def _nan_features(reason: str) -> dict:
    out: dict[str, Any] = {c: np.nan for c in MODEL_FEATURES + INFO_FEATURES}
    out["feature_status"] = reason
    return out


def head_roll_deg_per_beat(tau: np.ndarray, rotations: Rotation) -> float:
    """Rotation angle of the mean of ``R(tau + 1) R(tau)^-1`` (degrees per beat).

    Parameters
    ----------
    tau : (n,) array
        Sample times in beats, strictly increasing.
    rotations : Rotation
        Head orientation (body -> lab) at each sample.

    Returns
    -------
    float: the angle of the (chordal L2) mean rotation over all samples ``tau <= tau[-1] - 1``,
    with ``R(tau + 1)`` interpolated spherically between samples (as
    :class:`scipy.spatial.transform.Slerp` does); NaN when fewer than two such samples.
    """
    m = int(np.searchsorted(tau, tau[-1] - 1.0, side="right"))  # samples tau <= tau[-1] - 1
    if m < 2:
        return np.nan
    # Rotations shaped (n, 1): scipy (1.17) composes these with its vectorised numpy backend,
    # several times faster than 1-D rotation arrays (the Cython loop), and indexing them along
    # the first axis needs no renormalisation (as building each slice from quaternions would)
    r = Rotation.from_quat(rotations.as_quat()[:, None])
    steps = (r[:-1].inv() * r[1:]).as_rotvec()[:, 0]
    # R(tau + 1) as Slerp(tau, rotations) gives it; R(tau) at the samples themselves
    later = tau[:m] + 1.0
    ind = np.searchsorted(tau, later) - 1
    alpha = (later - tau[ind]) / (tau[ind + 1] - tau[ind])
    ahead = r[ind] * Rotation.from_rotvec((steps[ind] * alpha[:, None])[:, None])
    roll = (ahead * r[:m].inv()).as_quat()[:, 0]
    return float(np.rad2deg(Rotation.from_quat(roll).mean().magnitude()))


def finite_rotations(kind, quat=None, e3=None, e1=None) -> tuple[Rotation | None, np.ndarray | None]:
    """Rotations of the rows with a usable orientation, and which rows those are (None, None if none).

    Path modes need positions only: rows with a NaN (or zero) orientation are left out of the
    head-roll feature instead of failing the track."""
    if kind == "quaternion" and quat is not None:
        mask = np.isfinite(quat).all(axis=1) & (np.linalg.norm(np.nan_to_num(quat), axis=1) > 0)
        return (rotations_from_quaternions(quat[mask]), mask) if mask.sum() >= 2 else (None, None)
    if kind == "directors" and e3 is not None and e1 is not None:
        n3 = np.linalg.norm(np.nan_to_num(e3), axis=1)
        n1 = np.linalg.norm(np.nan_to_num(np.cross(np.nan_to_num(e3), np.nan_to_num(e1))), axis=1)
        mask = np.isfinite(e3).all(axis=1) & np.isfinite(e1).all(axis=1) & (n3 > 0) & (n1 > 0)
        return (rotations_from_directors(e3[mask], e1[mask]), mask) if mask.sum() >= 2 else (None, None)
    return None, None


def track_features(t: np.ndarray, p: np.ndarray, beat_frequency: float | None,
                   rotations=None, rotation_rows: np.ndarray | None = None) -> dict:
    """Features of one track (see the module docstring for each formula).

    Parameters
    ----------
    t : (n,) array
        Sample times in the track's time unit, strictly increasing.
    p : (n, 3) array
        Head positions in the track's length unit.
    beat_frequency : float or None
        Beats per time unit (Hz for seconds, 1 for beat-cycle time); None: estimated.
    rotations : scipy.spatial.transform.Rotation, optional
        Head orientation (body -> lab) per sample, for ``head_roll_deg_per_beat``.
    rotation_rows : (n,) bool array, optional
        When given, ``rotations`` holds only these samples (the others have no orientation):
        the beat frequency is then estimated from the positions, the head roll from those samples.

    Returns
    -------
    dict with the :data:`FEATURE_COLUMNS` except ``track_id``.
    """
    t = np.asarray(t, float)
    p = np.asarray(p, float)
    n = len(t)
    source = "meta" if beat_frequency else "estimated"
    out: dict[str, Any] = {"n_samples": n, "beat_frequency_source": source}
    if n < 8:
        return {**out, "n_beats": np.nan, "samples_per_beat": np.nan, "beat_frequency_hz": np.nan,
                **_nan_features(f"too short: {n} samples")}
    partial = rotation_rows is not None and not np.all(rotation_rows)
    if not beat_frequency:
        beat_frequency = estimate_beat_frequency(t, p, None if partial else rotations)
    out["beat_frequency_hz"] = beat_frequency
    tau = (t - t[0]) * beat_frequency
    out["n_beats"] = float(tau[-1])
    out["samples_per_beat"] = float((n - 1) / tau[-1]) if tau[-1] > 0 else np.nan
    if not np.isfinite(beat_frequency) or beat_frequency <= 0:
        return {**out, **_nan_features("no beat frequency: none in the metadata and none found in the track")}
    if tau[-1] < MIN_BEATS:
        return {**out, **_nan_features(f"too short: {tau[-1]:.1f} beats < {MIN_BEATS:g}")}
    if out["samples_per_beat"] < MIN_SAMPLES_PER_BEAT:
        return {**out, **_nan_features(
            f"sampled too coarsely: {out['samples_per_beat']:.1f} samples per beat < {MIN_SAMPLES_PER_BEAT:g}")}

    s = SAMPLES_PER_BEAT
    tau_u, pu = geo.lowpass_resample(tau, p, s)
    # independent samples: the input samples, at most two per low-passed harmonic per beat
    screw = geo.fit_screw(pu, s, n_independent=int(min(n, 2 * geo.LOWPASS_HARMONIC * tau[-1])))
    x_axis = geo.axis_coordinates(pu, screw)
    q = geo.corotating(pu, tau_u, screw, x=x_axis)
    avg, valid = geo.running_mean(q, s)
    wig = q[valid] - avg
    lw, vw = np.linalg.eigh(geo.covariance(wig))  # ascending
    lw = np.clip(lw, 0, None)
    amp = float(np.sqrt(2 * lw[2]))
    if amp <= 0:
        return {**out, **_nan_features("no wiggle: the path has no beat-scale motion")}
    theta = abs(screw.angle)
    r_avg = float(np.median(np.hypot(avg[:, 0], avg[:, 1])))
    # ribbon plane: spanned by the wiggle's major axis and the average path's tangent
    # (co-rotating coordinates: tangent = theta e_w x a + h e_w)
    a_mean = geo.column_sums(avg) / len(avg)
    tangent = np.array([-theta * a_mean[1], theta * a_mean[0], screw.advance])
    normal = np.cross(vw[:, 2], tangent)
    sin_tilt = np.hypot(normal[0], normal[1]) / np.linalg.norm(normal) if np.linalg.norm(normal) > 0 else 0.0
    kp = np.clip(np.linalg.eigvalsh(geo.covariance(pu)), 0, None)
    xy = x_axis[:, :2]  # the path projected on the plane normal to the axis
    loops = local_loops(xy, max_gap=int(round(LOOP_MAX_GAP_BEATS * s)),
                        min_area=LOOP_MIN_AREA * amp ** 2, min_radius=CENTRE_RADIUS * amp)
    head_roll = np.nan
    if rotations is not None:
        head_roll = head_roll_deg_per_beat(tau[rotation_rows] if partial else tau, rotations)
    out.update({
        "feature_status": "ok",
        "roll_deg_per_beat": float(np.rad2deg(screw.rotation)),
        "roll_significance": float(min(screw.significance, 1e6)),
        "ribbon_twist_deg_per_beat": float(np.rad2deg(theta) * sin_tilt),
        "avg_radius_ratio": r_avg / amp,
        "advance_ratio": screw.advance / amp,
        "pitch_angle_deg": 90.0 if screw.snapped else float(np.rad2deg(np.arctan2(screw.advance, r_avg * theta))),
        "wiggle_ellipticity": float(np.sqrt(lw[1] / lw[2])),
        "wiggle_nonplanarity": float(np.sqrt(lw[0] / lw[2])),
        "path_planarity": float(np.sqrt(kp[0] / kp[1])) if kp[1] > 0 else np.nan,
        "centre_pass_fraction": centre_pass_fraction(xy, s, CENTRE_RADIUS * amp),
        "loop_rate": len(loops) / float(tau_u[-1] - tau_u[0]),
        "screw_residual_ratio": screw.residual / amp,
        "screw_wiggle_amplitude": amp,
        "screw_average_path_radius": r_avg,
        "advance_per_beat": screw.advance,
        "handedness": float(np.sign(screw.angle)) if theta > 0 else 0.0,
        "head_roll_deg_per_beat": head_roll,
        "axis_x": screw.axis[0], "axis_y": screw.axis[1], "axis_z": screw.axis[2],
    })
    return out


def path_features(tracks: Tracks, beat_frequency: float | dict | None = None, n_jobs: int | None = 1) -> pd.DataFrame:
    """Path-mode features of every track (one row per track, never dropped).

    Parameters
    ----------
    tracks : Tracks
        3D tracks (positions in the file's length unit).
    beat_frequency : float or dict, optional
        Beats per time unit for all tracks, or per track id (``{track_id: f}``; tracks not in
        it fall back to the default); default: ``tracks.beat_frequency`` (sidecar), else
        estimated per track (``beat_frequency_source`` says which).
    n_jobs : int or None
        Worker processes over chunks of tracks (1: in this process; 0 or None: all available
        cores). The features do not depend on it.

    Returns
    -------
    DataFrame with :data:`FEATURE_COLUMNS`; ``feature_status`` is ``"ok"`` (possibly followed
    by ``"; "`` and a note, e.g. rows left out) or the reason the
    features are NaN. ``attrs["units"]`` gives each column's unit.
    """
    from ..parallel import map_partitions, parallel_worth_it

    if parallel_worth_it(tracks, n_jobs):  # whole tracks per worker process; same rows as one process
        return map_partitions(path_features, tracks, n_jobs=n_jobs, beat_frequency=beat_frequency)
    per_track = beat_frequency if isinstance(beat_frequency, dict) else {}
    fb_all = beat_frequency if (beat_frequency is not None and not per_track) else tracks.beat_frequency
    table = _TrackArrays.of(tracks)
    fb = [per_track.get(tid, fb_all) for tid in table.ids]
    rows = _all_features(table, fb)
    df = pd.DataFrame(rows).reindex(columns=FEATURE_COLUMNS)
    length = tracks.length_unit
    df.attrs["units"] = {"n_beats": "beat", "samples_per_beat": "1/beat", "beat_frequency_hz": "1/" + tracks.time_unit,
                         "roll_deg_per_beat": "deg/beat", "ribbon_twist_deg_per_beat": "deg/beat",
                         "pitch_angle_deg": "deg", "head_roll_deg_per_beat": "deg/beat", "loop_rate": "1/beat",
                         "screw_wiggle_amplitude": length, "screw_average_path_radius": length,
                         "advance_per_beat": f"{length}/beat"}
    return df


@dataclass
class _TrackArrays:
    """Columns of a whole track table as arrays, read once (per-track pandas indexing is slow).

    Track ``k`` is rows ``starts[k] .. starts[k + 1]`` (:class:`Tracks` keeps each track's rows
    together, sorted by time). ``clean[k]``: every row has finite t, x, y, z, so the track's
    arrays can be sliced directly; the other tracks take the per-row route of
    :func:`_rows_features` (missing rows left out, 2D tracks, partial orientation).
    """

    data: pd.DataFrame
    ids: list
    starts: np.ndarray
    t: np.ndarray
    pos: np.ndarray
    clean: np.ndarray
    kind: list  # orientation kind per clean track: "quaternion", "directors" or None
    quat: np.ndarray | None
    e3: np.ndarray | None
    e1: np.ndarray | None

    @classmethod
    def of(cls, tracks: Tracks) -> "_TrackArrays":
        data = tracks.data
        n = len(data)
        starts, ids = track_row_starts(data["track_id"])
        bounds = np.r_[starts, n]

        def per_track_all(flags):  # flag true on every row of each track
            return np.logical_and.reduceat(flags, starts) if n else np.zeros(0, bool)

        def per_track_any(cols):  # some row of each track has all of cols (orientation_kind's test)
            if not all(c in data.columns for c in cols) or not n:
                return np.zeros(len(starts), bool)
            return np.logical_or.reduceat(data[cols].notna().all(axis=1).to_numpy(), starts)

        has_z = "z" in data.columns
        clean = (per_track_all(data[["t", "x", "y", "z"]].notna().all(axis=1).to_numpy()) if has_z
                 else np.zeros(len(starts), bool))
        quat, dirs_e3, dirs_e1 = per_track_any(QUAT_COLUMNS), per_track_any(E3_COLUMNS), per_track_any(E1_COLUMNS)
        kind = ["quaternion" if q else ("directors" if d3 and d1 else None)
                for q, d3, d1 in zip(quat, dirs_e3, dirs_e1)]

        def cols(names, needed):
            return data[names].to_numpy(float) if needed else None

        return cls(data=data, ids=ids, starts=bounds, t=data["t"].to_numpy(float),
                   pos=Tracks.positions(data) if has_z else np.zeros((n, 3)), clean=clean, kind=kind,
                   quat=cols(QUAT_COLUMNS, quat.any()), e3=cols(E3_COLUMNS, (dirs_e3 & dirs_e1).any()),
                   e1=cols(E1_COLUMNS, (dirs_e3 & dirs_e1).any()))

    def __len__(self) -> int:
        return len(self.ids)

    def features(self, k: int, beat_frequency) -> dict:
        """Feature row of track ``k`` (never raises)."""
        a, b = self.starts[k], self.starts[k + 1]
        if not self.clean[k]:
            return {"track_id": self.ids[k], **_rows_features(self.data.iloc[a:b], beat_frequency)}
        try:
            if not _uses_rotations(self.t[a:b], beat_frequency):
                rot, mask = None, None  # too short or no usable beat frequency: the features stop before using them
            else:
                directors = self.kind[k] == "directors"
                rot, mask = finite_rotations(
                    self.kind[k],
                    self.quat[a:b] if self.kind[k] == "quaternion" and self.quat is not None else None,
                    self.e3[a:b] if directors and self.e3 is not None else None,
                    self.e1[a:b] if directors and self.e1 is not None else None)
            rec = track_features(self.t[a:b], self.pos[a:b], beat_frequency, rot, rotation_rows=mask)
        except Exception as exc:  # one failing track never stops the others
            rec = {"n_samples": int(b - a), **_nan_features(failure_status(exc))}
        return {"track_id": self.ids[k], **rec}


def _uses_rotations(t: np.ndarray, beat_frequency) -> bool:
    """False where :func:`track_features` returns before looking at the orientation (too short, or
    a given beat frequency that is unusable), so the rotations need not be built."""
    if len(t) < 8:
        return False
    if not beat_frequency:
        return True  # the beat frequency is estimated, from the orientation among others
    f = float(beat_frequency)
    return bool(np.isfinite(f) and f > 0 and (t[-1] - t[0]) * f >= MIN_BEATS)


def _rows_features(g: pd.DataFrame, beat_frequency) -> dict:
    """Features of one track's rows: the per-row route (rows with missing t/x/y/z left out, with a note)."""
    try:
        if "z" not in g.columns or g["z"].isna().all():
            return {"n_samples": len(g), **_nan_features("2D track: path modes need z positions")}
        good = g[["t", "x", "y", "z"]].notna().all(axis=1).to_numpy()
        g = g[good]
        kind = orientation_kind(g)
        rot, mask = finite_rotations(kind, g[QUAT_COLUMNS].to_numpy(float) if kind == "quaternion" else None,
                                     g[E3_COLUMNS].to_numpy(float) if kind == "directors" else None,
                                     g[E1_COLUMNS].to_numpy(float) if kind == "directors" else None)
        rec = track_features(g["t"].to_numpy(float), Tracks.positions(g), beat_frequency, rot, rotation_rows=mask)
        if not good.all():
            rec["feature_status"] = f"{rec['feature_status']}; {(~good).sum()} rows with missing t/x/y/z left out"
        return rec
    except Exception as exc:  # one failing track never stops the others
        return {"n_samples": len(g), **_nan_features(failure_status(exc))}


def _all_features(table: _TrackArrays, beat_frequency: list) -> list[dict]:
    """Feature rows of every track, in order, with one BLAS thread (small matrices)."""
    from ..parallel import one_thread

    with one_thread():
        return [table.features(k, beat_frequency[k]) for k in range(len(table))]
