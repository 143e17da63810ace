"""Per-cell and per-beat flagellar beat analysis of Tracks that carry a centreline.

Columns of :func:`beat_analysis` (one row per track; frequencies in Hz, lengths in um):

* ``beat_frequency_hz``, ``beat_se_hz``: body-frame beat frequency and its standard error
  (spread of the estimates at the single arclengths); ``beat_status`` (``ok``, ``band_edge``,
  ``outside_band``, ``ambiguous``, ``too_short``, ``no_signal``, ``no_beat`` -- an immotile or
  drifting cell, see :func:`spermtrack.conditioning.motility_state`), ``beat_note`` (why),
  ``beat_confidence`` (0..1), ``resolution_hz`` (fps / frames), ``band_lo_hz``, ``band_hi_hz``;
* ``roll_hz`` (signed, right-handed about the precession axis), ``roll_per_beat_deg``,
  ``roll_hz_continuous`` and ``roll_se_hz`` (unwrapped beat-plane angle), ``roll_method``,
  ``map_spread_deg`` (0 for a steady swimmer);
* ``wave_rate_hz``: phase rate of the travelling wave fitted per frame (an independent beat
  estimate that picks the fundamental among the spectral lines);
* ``lab_peak_hz``: strongest line of the lab-frame lateral displacement in the band (what a
  lab-frame analysis reports: f - |f_roll| or f + |f_roll| for a rolling cell);
* ``wavenumber_per_um``, ``wavelength_um``, ``amplitude_slope`` (major amplitude per um of
  axial distance from the junction), ``out_of_plane_ratio`` (minor / major amplitude, 0 =
  planar), ``mean_curvature_per_um`` (time- and arc-averaged in-plane curvature: the static
  asymmetry), ``n_frames``, ``frames_with_axes``, ``duration_s``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..tracks import Tracks
from .frame import AXIS_WINDOW_UM, DEFAULT_AXIS_FIT, PLANE_WINDOW_UM, body_coordinates, body_frames, centreline_array
from .roll import continuous_roll, frame_rotations, roll_estimate
from .shape import SMOOTH_UM, shape_signals
from .spectrum import band_peak, fill_gaps

#: Search band [Hz] when neither the call, the sidecar's species nor a preset gives one.
DEFAULT_BAND_HZ = (5.0, 80.0)
#: Arclengths [um] whose body-frame tangent angle feeds the beat spectrum.
SIGNAL_ARCS_UM = (10.0, 15.0, 20.0, 25.0, 30.0, 35.0)


def default_band(tracks: Tracks) -> tuple[tuple[float, float], str]:
    """Beat search band [Hz] and where it came from (sidecar, species preset, or the default)."""
    band = tracks.meta.get("beat_band_hz")
    if band:
        return (float(band[0]), float(band[1])), "sidecar"
    species = tracks.meta.get("species")
    if species:
        try:  # species presets (optional module)
            from ..species import get_species  # type: ignore[attr-defined]

            preset = get_species(species)
            lo, hi = preset.beat_band_hz
            return (float(lo), float(hi)), f"species {species}"
        except (ImportError, KeyError, ValueError, AttributeError):
            pass
    return DEFAULT_BAND_HZ, "default"


@dataclass
class CellState:
    """Intermediate per-track arrays shared by the analyses (frames on a uniform grid)."""

    track_id: str
    fps: float
    t: np.ndarray            # (F,) s
    arc: np.ndarray          # (P,) um
    lab: np.ndarray          # (F, P, 3) um
    frames: dict             # body_frames() output
    body: np.ndarray         # (F, P, 3) um
    shape: dict              # shape_signals() output
    signal_cols: list
    windows: tuple = (AXIS_WINDOW_UM, PLANE_WINDOW_UM)
    junction_um: float = 2.0
    axis_fit: str = DEFAULT_AXIS_FIT


def _uniform(t: np.ndarray, c: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Place frames on a uniform grid (missing frames NaN)."""
    idx = np.rint((t - t[0]) * fps).astype(int)
    n = int(idx.max()) + 1
    full = np.full((n, c.shape[1], 3), np.nan)
    full[idx] = c
    return t[0] + np.arange(n) / fps, full


def late_starts(arc: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Frames (F,) whose trace starts down the flagellum (first point not the head): the
    conditioning step's detector with its default tolerance, so that an unconditioned import
    does not feed them to the body frame (a conditioned one has dropped them already)."""
    from ..conditioning.detect import late_trace_starts
    from ..conditioning.settings import ConditioningSettings

    traces: list = []
    for frame in c:
        ok = np.isfinite(frame).all(axis=1)
        traces.append((arc[ok] - arc[ok][0], frame[ok]) if ok.sum() >= 2 else None)
    heads = np.array([tr[1][0] if tr is not None else [np.nan] * 3 for tr in traces])
    late, _ = late_trace_starts(heads, traces, ConditioningSettings().trace_start_tolerance_um)
    return late


def cell_state(tracks: Tracks, track_id: str, *, fps: float | None = None,
               axis_window_um: tuple[float, float] = AXIS_WINDOW_UM,
               plane_window_um: tuple[float, float] = PLANE_WINDOW_UM, junction_um: float = 2.0,
               signal_arcs_um: tuple[float, ...] = SIGNAL_ARCS_UM, smooth_um: float = SMOOTH_UM,
               axis_fit: str = DEFAULT_AXIS_FIT) -> CellState:
    """Body frame, body-frame centreline and shape signals of one track's centreline.

    Frames are placed on the uniform grid of ``fps`` (missing frames NaN); frames whose trace
    starts mid-flagellum (:func:`late_starts`) are set missing. ``axis_fit``: how xi3 is found
    (:func:`spermtrack.beat.body_frames`).
    """
    if tracks.centreline is None:
        raise ValueError("these tracks have no flagellum centreline (only SpermQ-MF imports carry one)")
    fps = float(fps or tracks.fps or 0)
    if not fps > 0:
        raise ValueError("the frame rate is unknown: give fps")
    t, arc, c = centreline_array(tracks.centreline, track_id)
    if len(arc) < 5:
        raise ValueError(f"track {track_id}: the centreline has {len(arc)} arc position(s); at least 5 are needed")
    t, c = _uniform(t, c, fps)
    late = late_starts(arc, c)
    c[late] = np.nan
    fr = body_frames(arc, c, axis_window_um=axis_window_um, plane_window_um=plane_window_um,
                     junction_um=junction_um, axis_fit=axis_fit)
    body = body_coordinates(c, fr["head"], fr["e3"], fr["e1"])
    shape = shape_signals(body, arc, smooth_um)
    s = arc - arc[0]
    cols = sorted({int(np.argmin(np.abs(s - a))) for a in signal_arcs_um if a <= s.max()})
    return CellState(str(track_id), fps, t, arc, c, fr, body, shape, cols, (axis_window_um, plane_window_um),
                     junction_um, fr["axis_fit"])


def wave_phase(state: CellState) -> np.ndarray:
    """Unwrapped phase [rad] (F,) of the travelling wave fitted in each frame, on every frame
    (missing frames interpolated); it advances by 2 pi per beat."""
    ph = state.frames["phase"]
    ok = np.isfinite(ph)
    if ok.sum() < 8:
        return np.full(len(ph), np.nan)
    return np.interp(state.t, state.t[ok], np.unwrap(ph[ok]))


def wave_rate_hz(state: CellState) -> float:
    """|d phase / dt| / 2 pi of the fitted travelling wave [Hz] (least squares over the record)."""
    phase = wave_phase(state)
    if not np.isfinite(phase).all():
        return float("nan")
    return float(abs(np.polyfit(state.t, phase, 1)[0]) / (2 * np.pi))


def _lab_lateral(state: CellState) -> np.ndarray:
    """Lab-frame lateral displacement (perpendicular to the mean head axis) at the signal arcs."""
    e3 = state.frames["e3"]
    if not np.isfinite(e3).any():
        return np.full((len(e3), 1), np.nan)
    m = np.nanmean(e3, axis=0)
    m = m / np.linalg.norm(m)
    rel = state.lab[:, state.signal_cols, :] - state.frames["head"][:, None, :]
    lat = rel - np.einsum("fpk,k->fp", rel, m)[..., None] * m
    return lat.reshape(len(lat), -1)


def _cell_row(state: CellState, band: tuple[float, float], band_source: str) -> dict:
    fr, sh = state.frames, state.shape
    signals = sh["tangent_angle"][:, state.signal_cols]
    rate = wave_rate_hz(state)
    pk = band_peak(signals, state.fps, band, expected_hz=rate if band[0] <= rate <= band[1] else None)
    f = pk["frequency_hz"]
    roll = roll_estimate(fr["e3"], fr["e1"], state.fps, f if pk["status"] in ("ok", "ambiguous") else np.nan)
    lab = band_peak(_lab_lateral(state), state.fps, band)
    wave = body_frames(state.arc, state.lab, axis_window_um=state.windows[0], plane_window_um=state.windows[1],
                       junction_um=state.junction_um, static_bend=False, axis_fit=state.axis_fit)  # the wave alone, as fit_xyz
    k = wave["wavenumber_per_um"]
    s = state.arc - state.arc[0]
    inwin = (s >= PLANE_WINDOW_UM[0]) & (s <= s.max())
    with np.errstate(invalid="ignore"):
        kappa = np.nanmean(sh["curvature"][:, inwin]) if np.isfinite(sh["curvature"][:, inwin]).any() else np.nan
    return {
        "track_id": state.track_id,
        "beat_frequency_hz": f, "beat_se_hz": pk["se_hz"], "beat_status": pk["status"], "beat_note": pk["note"],
        "beat_confidence": pk["confidence"], "resolution_hz": pk["resolution_hz"],
        "band_lo_hz": band[0], "band_hi_hz": band[1], "band_source": band_source,
        "roll_hz": roll["roll_hz"], "roll_per_beat_deg": roll["roll_per_beat_deg"],
        "roll_hz_continuous": roll["roll_hz_continuous"], "roll_se_hz": roll["roll_se_hz"],
        "roll_method": roll["roll_method"], "map_spread_deg": roll["map_spread_deg"],
        "lab_peak_hz": lab["frequency_hz"], "wave_rate_hz": rate,
        "wavenumber_per_um": k, "wavelength_um": 2 * np.pi / k if k else np.nan,
        "amplitude_slope": float(np.nanmedian(wave["amplitude"])) if np.isfinite(wave["amplitude"]).any() else np.nan,
        "out_of_plane_ratio": float(np.nanmedian(wave["out_of_plane"])) if np.isfinite(wave["out_of_plane"]).any()
        else np.nan,
        "mean_curvature_per_um": kappa,
        "n_frames": len(state.t), "frames_with_axes": int((np.isfinite(fr["e3"]).all(axis=1)
                                                           & np.isfinite(fr["e1"]).all(axis=1)).sum()),
        "duration_s": len(state.t) / state.fps,
    }


def _states(tracks: Tracks, failures: dict | None = None, **kw):
    """(track_id, CellState) of every track with a centreline; tracks that cannot be analysed go
    into ``failures`` (track_id -> reason) instead."""
    if tracks.centreline is None:
        raise ValueError("these tracks have no flagellum centreline (only SpermQ-MF imports carry one)")
    ids = [t for t in tracks.track_ids if (tracks.centreline["track_id"].astype(str) == t).any()]
    for tid in ids:
        try:
            state = cell_state(tracks, tid, **kw)
        except (ValueError, np.linalg.LinAlgError) as exc:
            if failures is not None:
                failures[tid] = str(exc)
            continue
        yield tid, state


def beat_analysis(tracks: Tracks, *, band_hz: tuple[float, float] | None = None, fps: float | None = None,
                  axis_window_um: tuple[float, float] = AXIS_WINDOW_UM,
                  plane_window_um: tuple[float, float] = PLANE_WINDOW_UM, junction_um: float = 2.0,
                  axis_fit: str = DEFAULT_AXIS_FIT) -> pd.DataFrame:
    """Beat, roll and waveform summary per cell (columns: module docstring).

    Parameters
    ----------
    tracks : Tracks with a ``centreline`` (um, s).
    band_hz : (lo, hi) physiological beat search band [Hz]; default the sidecar's
        ``beat_band_hz``, the species preset, else ``DEFAULT_BAND_HZ``.
    fps : frame rate [Hz]; default the sidecar's.
    axis_window_um, plane_window_um : arc windows of the xi3 fit and of the beat plane [um].
    junction_um : head centre to flagellum junction along xi3 [um].
    axis_fit : how xi3 is found (:func:`spermtrack.beat.body_frames`; default ``"auto"``).
    """
    band, source = (tuple(band_hz), "option") if band_hz is not None else default_band(tracks)
    rows = []
    failures: dict[str, str] = {}
    for tid, st in _states(tracks, failures, fps=fps, axis_window_um=axis_window_um,
                           plane_window_um=plane_window_um, junction_um=junction_um, axis_fit=axis_fit):
        try:
            rows.append(_cell_row(st, band, source))  # type: ignore[arg-type]
        except (ValueError, np.linalg.LinAlgError) as exc:
            failures[tid] = str(exc)
    rows += [{"track_id": tid, "beat_status": "no_signal", "beat_note": f"not analysed: {why}"}
             for tid, why in failures.items()]
    out = pd.DataFrame(rows)
    if len(out):
        _mark_no_beat(out, tracks)
    return out


def _mark_no_beat(table: pd.DataFrame, tracks: Tracks) -> None:
    """Cells whose flagellum does not change shape (the conditioning step's motility test) and whose
    spectrum has no clear line: status no_beat. A clear line (status ok) is kept, with a note."""
    from ..conditioning.motility import motility_state

    try:
        mot = motility_state(tracks).set_index("track_id")
    except (ValueError, KeyError):
        return
    for i, tid in enumerate(table["track_id"]):
        if tid in mot.index and mot.loc[tid, "motility"] in ("immotile", "drifting"):
            if table.loc[i, "beat_status"] == "ok":
                table.loc[i, "beat_note"] = (f"the motility test calls this cell {mot.loc[tid, 'motility']} "
                                             f"({mot.loc[tid, 'reason']}), but the body-frame line is clear")
                continue
            table.loc[i, "beat_status"] = "no_beat"
            table.loc[i, "beat_note"] = (f"{mot.loc[tid, 'motility']}: the flagellum does not change shape "
                                         f"({mot.loc[tid, 'reason']}); the spectral values are noise")


def beat_frequency(tracks: Tracks, **kw) -> pd.DataFrame:
    """Only the beat-frequency columns of :func:`beat_analysis`."""
    df = beat_analysis(tracks, **kw)
    cols = ["track_id", "beat_frequency_hz", "beat_se_hz", "beat_status", "beat_note", "beat_confidence",
            "resolution_hz", "band_lo_hz", "band_hi_hz"]
    return df[[c for c in cols if c in df.columns]]


def beat_phase(signal: np.ndarray, fps: float, f: float) -> np.ndarray:
    """Unwrapped phase [rad] of a beat signal (F,), band-passed to 0.5 f .. 1.5 f (analytic signal)."""
    x = fill_gaps(signal[:, None])[:, 0]
    if not np.isfinite(x).all():
        return np.full(len(signal), np.nan)
    x = x - x.mean()
    freq = np.fft.fftfreq(len(x), 1.0 / fps)
    gain = np.where((freq >= 0.5 * f) & (freq <= 1.5 * f), 2.0, 0.0)  # positive frequencies only
    return np.unwrap(np.angle(np.fft.ifft(np.fft.fft(x) * gain)))


def per_beat(tracks: Tracks, *, band_hz: tuple[float, float] | None = None, fps: float | None = None,
             beats_per_window: int = 1, **kw) -> pd.DataFrame:
    """One row per cell per beat (or per ``beats_per_window`` beats).

    Columns: ``track_id, beat`` (index from 0), ``t_start_s, t_end_s``, ``beat_frequency_hz``
    (phase slope of the body-frame tangent angle), ``roll_hz`` (slope of the unwrapped
    beat-plane angle), ``wavenumber_per_um``, ``amplitude_slope`` and ``amplitude_um`` (major
    amplitude at the distal end of the beat-plane window), ``mean_curvature_per_um`` (static
    asymmetry), ``out_of_plane_ratio``, ``n_frames``. Windows are cut where the body-frame beat
    phase passes a multiple of 2 pi; windows that start within half a beat of the record's start
    or end within one beat of its end are not reported (the phase of a finite record is least
    accurate at its ends). The cell's beat frequency comes from
    :func:`beat_analysis`.
    """
    cells = beat_analysis(tracks, band_hz=band_hz, fps=fps, **kw).set_index("track_id")
    rows = []
    for tid, st in _states(tracks, fps=fps, **kw):
        f = cells.loc[tid, "beat_frequency_hz"] if tid in cells.index else np.nan
        if not np.isfinite(f):
            continue
        phase = beat_phase(st.shape["tangent_angle"][:, st.signal_cols[len(st.signal_cols) // 2]], st.fps, f)
        if not np.isfinite(phase).all():
            continue
        phase = phase - phase[0]
        idx = np.floor(phase / (2 * np.pi * beats_per_window)).astype(int)
        rot, frames = frame_rotations(st.frames["e3"], st.frames["e1"])
        s = st.arc - st.arc[0]
        zeta_max = float(s.max()) - 2.0
        windows = np.unique(idx)
        for b in windows:
            m = np.flatnonzero(idx == b)
            # the phase of a finite record is least accurate within about a beat of its ends
            if len(m) < 4 or st.t[m[0]] < st.t[0] + 0.5 / f or st.t[m[-1]] > st.t[-1] - 1.0 / f:
                continue
            tt = st.t[m]
            fb = np.polyfit(tt, phase[m], 1)[0] / (2 * np.pi)
            roll_hz = np.nan
            if rot is not None:
                sel = np.isin(frames, m)
                if sel.sum() >= 3:
                    roll_hz = continuous_roll(rot[np.flatnonzero(sel)], frames[sel], st.fps)["rate_hz"]
            sub = body_frames(st.arc, st.lab[m], axis_window_um=st.windows[0], plane_window_um=st.windows[1],
                              junction_um=st.junction_um, static_bend=False, axis_fit=st.axis_fit)
            with np.errstate(invalid="ignore"):
                amp = float(np.nanmedian(sub["amplitude"]))
                rows.append({"track_id": tid, "beat": int(b), "t_start_s": float(tt[0]), "t_end_s": float(tt[-1]),
                             "beat_frequency_hz": float(fb), "roll_hz": float(roll_hz),
                             "wavenumber_per_um": sub["wavenumber_per_um"], "amplitude_slope": amp,
                             "amplitude_um": amp * zeta_max,
                             "mean_curvature_per_um": float(np.nanmean(st.shape["curvature"][m])),
                             "out_of_plane_ratio": float(np.nanmedian(sub["out_of_plane"])), "n_frames": len(m)})
    return pd.DataFrame(rows)


def kymographs(tracks: Tracks, *, fps: float | None = None, **kw) -> pd.DataFrame:
    """Body-frame shape kymographs, long form: ``track_id, t, s`` and per point ``curvature_per_um``
    (in-plane, signed), ``curvature_3d_per_um``, ``torsion_per_um``, ``tangent_angle_rad``,
    ``out_of_plane_angle_rad``, ``xi1_um, xi2_um, xi3_um`` (body-frame position from the head)."""
    out = []
    for tid, st in _states(tracks, fps=fps, **kw):
        F, P = st.body.shape[:2]
        sh = st.shape
        df = pd.DataFrame({"track_id": tid, "t": np.repeat(st.t, P), "s": np.tile(st.arc - st.arc[0], F),
                           "curvature_per_um": sh["curvature"].ravel(), "curvature_3d_per_um": sh["curvature_3d"].ravel(),
                           "torsion_per_um": sh["torsion"].ravel(), "tangent_angle_rad": sh["tangent_angle"].ravel(),
                           "out_of_plane_angle_rad": sh["out_of_plane_angle"].ravel(),
                           "xi1_um": st.body[..., 0].ravel(), "xi2_um": st.body[..., 1].ravel(),
                           "xi3_um": st.body[..., 2].ravel()})
        out.append(df[np.isfinite(df["xi1_um"])])
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame()
