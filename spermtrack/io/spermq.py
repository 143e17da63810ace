"""SpermQ-MF 3D flagellum exports: ``<name>_coordX.txt``, ``_coordY.txt``, ``_coordZ.txt``.

Layout of each file (tab separated; Latin-1 or UTF-8; decimal commas or points):
line 1 ``time<TAB>arc length (micron)``; line 2 a blank cell then the arc positions (um);
then one line per frame: the frame index, then the coordinate (um) at each arc position
(cells may be empty = missing); then, after a blank line, a free-text footer (ignored).

From the centreline ``c(s, frame)`` the importer derives a head track (xi3 head to flagellum, xi1 in the beat plane) with the
body frame of :func:`spermtrack.beat.body_frames` (one formula, shared with ``spermtrack beat``):

* position: the arc-0 point (SpermQ-MF's first trace point is the head centre), moved by
  ``head_offset_um`` along -xi3 (towards the head tip) when given; optionally smoothed in time
  with a Savitzky-Golay filter over ``smooth_frames`` frames (order 2);
* xi3: first the least-squares slope dc/ds over the proximal arc window ``axis_window_um``
  (default 2.5-10 um; the first microns of a multifocal trace have the worst z precision),
  pointing from the head towards the flagellum; then (``axis_fit``, default ``"auto"``) refined
  so that it does not swing with the beat relative to the head (the flagellum's rigid tilt, or
  the junction tangent of a clamped beat: :func:`spermtrack.beat.body_frames`); the method used
  is in ``meta["spermq"]["axis_fit"]``;
* xi1: the beat plane of each frame alone (a travelling-wave fit of the lateral displacement
  in ``plane_window_um``), sign-continuous in time: it follows any roll rate;
* the beat frequency: the body-frame spectral line of :func:`spermtrack.beat.beat_analysis`
  in the search band ``band_hz``; the sidecar gets ``beat_frequency_hz`` only when its status is
  ``ok`` (status, note and the roll in ``meta["spermq"]``), unless ``beat_frequency_hz`` is given.

The centreline is kept as ``Tracks.centreline`` (columns ``track_id, t, s, x, y, z``).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.signal import savgol_filter

from ..beat.frame import AXIS_WINDOW_UM, DEFAULT_AXIS_FIT, PLANE_WINDOW_UM, body_frames
from ..orientation import E1_COLUMNS, E3_COLUMNS
from ..problems import Problem
from ..tracks import Tracks
from .finalize import finalize_tracks

AXES = ("X", "Y", "Z")
_SUFFIX = re.compile(r"_coord[XYZ]\.txt$", re.IGNORECASE)


def spermq_files(path: str | Path) -> dict[str, Path]:
    """The three files of an export, from any one of them (or the common prefix)."""
    path = Path(path)
    stem = _SUFFIX.sub("", path.name)
    files = {a: path.with_name(f"{stem}_coord{a}.txt") for a in AXES}
    missing = [str(p) for p in files.values() if not p.exists()]
    if missing:
        raise ValueError(f"{path}: SpermQ-MF export needs all three files; missing {missing}")
    return files


def looks_like_spermq(first_line: str) -> bool:
    return first_line.lower().startswith("time\t") and "arc length" in first_line.lower()


def _num(cell: str) -> float:
    cell = cell.strip()
    if not cell:
        return np.nan
    return float(cell.replace(",", "."))


def parse_spermq_file(path: Path, problems: list[Problem]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One coordinate file -> ``(frames (F,), arc (P,) um, values (F, P) um, NaN = missing)``."""
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = text.splitlines()
    if len(lines) < 2 or not looks_like_spermq(lines[0]):
        raise ValueError(f"{path}: not a SpermQ-MF coordinate file (line 1 should be 'time<TAB>arc length (micron)')")
    head = lines[1].split("\t")
    try:
        arc = np.array([_num(c) for c in head[1:] if c.strip()])
    except ValueError as exc:
        raise ValueError(f"{path}: line 2 (arc positions): {exc}") from None
    frames, rows = [], []
    for i, line in enumerate(lines[2:]):
        cells = line.split("\t")
        if not line.strip() or not re.fullmatch(r"\s*-?\d+([.,]0*)?\s*", cells[0]):
            n_footer = len([ln for ln in lines[2 + i:] if ln.strip()])
            if n_footer:
                problems.append(Problem("footer", f"free-text footer of {n_footer} lines ignored", severity="info",
                                        file=str(path)))
            break
        vals = np.full(len(arc), np.nan)
        for j, c in enumerate(cells[1:]):
            if not c.strip():
                continue
            if j >= len(arc):
                problems.append(Problem.for_rows("extra_cells", "values beyond the last arc position ignored", [i],
                                                 severity="warning", file=str(path)))
                break
            try:
                vals[j] = _num(c)
            except ValueError:
                problems.append(Problem.for_rows("not_a_number", f"cell {c!r} at arc {arc[j]:g} um is not a number",
                                                 [i], file=str(path)))
        frames.append(int(float(cells[0].replace(",", "."))))
        rows.append(vals)
    if not rows:
        raise ValueError(f"{path}: no frame lines")
    return np.array(frames), arc, np.vstack(rows)


def read_spermq(path: str | Path, *, fps: float | None = None, beat_frequency_hz: float | None = None,
                axis_window_um: tuple[float, float] = AXIS_WINDOW_UM,
                plane_window_um: tuple[float, float] = PLANE_WINDOW_UM, band_hz: tuple[float, float] | None = None,
                head_offset_um: float = 0.0, smooth_frames: int | None = None, track_id: str | None = None,
                axis_fit: str = DEFAULT_AXIS_FIT) -> Tracks:
    """Read a SpermQ-MF export (any of its three files) into a head track with full orientation.

    Parameters
    ----------
    path : str or Path
        ``<name>_coordX.txt`` (or Y/Z); the other two are found next to it.
    fps : float
        Frames per second (the files hold frame indices only). Required.
    beat_frequency_hz : float, optional
        The cell's beat frequency [Hz], written to the sidecar as given; default: measured in the
        body frame and written only when the measurement's status is ``ok``.
    axis_window_um : (lo, hi)
        Arc window [um] of the xi3 fit.
    plane_window_um : (lo, hi)
        Arc window [um] of the beat-plane (xi1) estimate.
    band_hz : (lo, hi), optional
        Beat search band [Hz]; default the species preset or ``spermtrack.beat.DEFAULT_BAND_HZ``.
    head_offset_um : float
        Report the head point this far from arc 0 along -xi3 (um); 0 = the arc-0 point.
    smooth_frames : int, optional
        Savitzky-Golay window (frames, odd, order 2) for the head position; None = no smoothing.
    track_id : str, optional
        Track name; default the export's name.
    axis_fit : {"auto", "tilt", "clamped", "slope", "tangent"}
        How the head axis xi3 is found (:func:`spermtrack.beat.body_frames`); ``"slope"`` is the
        former proximal slope, whose swing with the beat biases psi3 high.

    Returns
    -------
    Tracks
        One track, ``t`` in s, ``x y z`` um, directors ``e3``, ``e1``; ``.centreline`` holds the
        flagellum (``track_id, t, s, x, y, z``; ``s`` um from arc 0).
    """
    if fps is None or not fps > 0:
        raise ValueError(f"{path}: SpermQ-MF files hold frame indices only: give the frame rate (fps=..., CLI --fps)")
    files = spermq_files(path)
    problems: list[Problem] = []
    parsed = {a: parse_spermq_file(p, problems) for a, p in files.items()}
    frames, arc, _ = parsed["X"]
    for a in ("Y", "Z"):
        f2, arc2, _ = parsed[a]
        if len(f2) != len(frames) or (f2 != frames).any():
            raise ValueError(f"{files[a]}: frame indices differ from {files['X'].name}")
        if len(arc2) != len(arc) or not np.allclose(arc2, arc):
            raise ValueError(f"{files[a]}: arc positions differ from {files['X'].name}")
    c = np.stack([parsed[a][2] for a in AXES], axis=-1)
    partial = np.isfinite(c).any(axis=2) & ~np.isfinite(c).all(axis=2)
    if partial.any():
        problems.append(Problem.for_rows("partial_point", f"{int(partial.sum())} centreline points have only some "
                                         "of X/Y/Z: treated as missing", np.flatnonzero(partial.any(axis=1)),
                                         severity="warning", file=str(files["X"])))
    frame_info = body_frames(arc, c, axis_window_um=axis_window_um, plane_window_um=plane_window_um,
                             axis_fit=axis_fit)
    head, e3, e1 = frame_info["head"], frame_info["e3"], frame_info["e1"]
    if head_offset_um:
        head = head - head_offset_um * e3
    if smooth_frames:
        ok = np.isfinite(head).all(axis=1)
        if ok.sum() > smooth_frames:
            # missing frames are bridged linearly for the filter (uniform spacing), then left missing
            filled = np.column_stack([np.interp(frames, frames[ok], head[ok, k]) for k in range(3)])
            head = np.where(ok[:, None], savgol_filter(filled, smooth_frames | 1, 2, axis=0), np.nan)
    name = track_id or _SUFFIX.sub("", files["X"].name)
    t = frames / float(fps)
    for mask, kind, why in [(~np.isfinite(e3).all(axis=1) & np.isfinite(head).all(axis=1), "no_head_axis",
                             f"the centreline points at arc {axis_window_um[0]:g}-{axis_window_um[1]:g} um are too few (< 3) "
                             "or span less than 2/3 of that window: no xi3"),
                            (np.isfinite(e3).all(axis=1) & np.isfinite(head).all(axis=1) & ~np.isfinite(e1).all(axis=1),
                             "no_beat_plane",
                             f"no beat plane (fewer than 6 points at arc {plane_window_um[0]:g}-{plane_window_um[1]:g} um or "
                             "no lateral displacement): orientation e3 only")]:
        if mask.any():
            problems.append(Problem.for_rows(kind, why, np.flatnonzero(mask), severity="warning",
                                             file=str(files["X"]), track_id=name))
    raw = pd.DataFrame({"track_id": name, "t": t, "x": head[:, 0], "y": head[:, 1], "z": head[:, 2]})
    raw[E3_COLUMNS] = e3
    raw[E1_COLUMNS] = e1
    raw["_row"] = np.arange(len(raw))
    meta: dict[str, Any] = {"fps": float(fps), "source_units": {"length": "um", "time": "frame"},
            "spermq": {"files": [p.name for p in files.values()], "axis_window_um": list(axis_window_um),
                       "plane_window_um": list(plane_window_um), "head_offset_um": head_offset_um,
                       "smooth_frames": smooth_frames, "axis_fit": frame_info["axis_fit"],
                       "wavenumber_per_um": float(frame_info["wavenumber_per_um"])}}
    if beat_frequency_hz:
        meta["beat_frequency_hz"] = float(beat_frequency_hz)
        meta["spermq"]["beat_frequency_source"] = "given"
    tracks = finalize_tracks(raw, meta, problems, file=str(files["X"]), source_format="spermq-mf",
                             length_unit="um", time_unit="s", fps=fps)
    F, P = c.shape[:2]
    cl = pd.DataFrame({"track_id": name, "t": np.repeat(t, P), "s": np.tile(arc - arc[0], F),
                       "x": c[:, :, 0].ravel(), "y": c[:, :, 1].ravel(), "z": c[:, :, 2].ravel()})
    tracks.centreline = cl[np.isfinite(cl[["x", "y", "z"]].to_numpy()).all(axis=1)].reset_index(drop=True)
    _measure_beat(tracks, band_hz, given=bool(beat_frequency_hz), axis_window_um=axis_window_um,
                  plane_window_um=plane_window_um, axis_fit=axis_fit)
    return tracks


def _measure_beat(tracks: Tracks, band_hz, *, given: bool, **windows) -> None:
    """Body-frame beat and roll into ``meta["spermq"]``; ``beat_frequency_hz`` only when confident."""
    from ..beat import beat_analysis

    sq = tracks.meta["spermq"]
    try:
        row = beat_analysis(tracks, band_hz=band_hz, **windows).iloc[0].to_dict()
    except (ValueError, IndexError, np.linalg.LinAlgError) as exc:
        sq.update(beat_status="no_signal", beat_note=f"beat analysis failed: {exc}")
        return
    for key in ("beat_frequency_hz", "beat_status", "beat_note", "beat_confidence", "band_lo_hz", "band_hi_hz",
                "roll_hz", "roll_per_beat_deg"):
        v = row.get(key)
        sq[key if key != "beat_frequency_hz" else "beat_frequency_hz_measured"] = (
            float(v) if isinstance(v, (float, np.floating)) and np.isfinite(v) else (None if isinstance(
                v, (float, np.floating)) else v))
    if not given:
        if row.get("beat_status") == "ok":
            tracks.meta["beat_frequency_hz"] = float(row["beat_frequency_hz"])
            sq["beat_frequency_source"] = "measured (body frame)"
        else:
            sq["beat_frequency_source"] = "none"
            tracks.problems.append(Problem("beat_frequency", f"no confident beat frequency: {row.get('beat_status')}"
                                           f" ({row.get('beat_note')}); the sidecar has none", severity="warning",
                                           track_id=str(row.get("track_id"))))
