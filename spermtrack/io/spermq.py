"""SpermQ-MF 3D flagellum exports: ``<name>_coordX.txt``, ``_coordY.txt``, ``_coordZ.txt``.

Layout of each file (tab separated; Latin-1 or UTF-8; decimal commas or points):
line 1 ``time<TAB>arc length (micron)``; line 2 a blank cell then the arc positions (um);
then one line per frame: the frame index, then the coordinate (um) at each arc position
(cells may be empty = missing); then, after a blank line, a free-text footer (ignored).

From the centreline ``c(s, frame)`` the importer derives a head track (xi3 head to flagellum, xi1 in the beat plane):

* position: the arc-0 point (SpermQ-MF's first trace point is the head centre), moved by
  ``head_offset_um`` along -xi3 (towards the head tip) when given; optionally smoothed in time
  with a Savitzky-Golay filter over ``smooth_frames`` frames (order 2);
* xi3: the least-squares slope dc/ds over the proximal ``proximal_length_um`` (default 5 um),
  normalised: it points from the head towards the flagellum;
* xi1: the principal direction of the lateral displacement (perpendicular to xi3, relative to
  the head point) of the flagellum up to ``beat_plane_length_um`` (default 20 um), pooled over
  a sliding window of one beat (``fps / beat_frequency_hz`` frames; the beat frequency is
  estimated from the lateral-displacement spectrum when not given), orthogonalised against
  xi3; its sign is continuous in time and chosen at the start so the mean lateral displacement
  of the first window is >= 0 (a convention: the sign of xi1 is not observable for a symmetric beat).

The centreline is kept as ``Tracks.centreline`` (columns ``track_id, t, s, x, y, z``).
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.ndimage import uniform_filter1d
from scipy.signal import savgol_filter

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


def _slope(s: np.ndarray, c: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least-squares slope dc/ds per frame; ``c`` (F, P, 3), ``w`` (F, P) 0/1."""
    sw = w.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        sbar = (w * s).sum(axis=1, keepdims=True) / sw
        cz = np.where(w[..., None] > 0, c, 0.0)
        cbar = (w[..., None] * cz).sum(axis=1, keepdims=True) / sw[..., None]
        ds = (s - sbar) * w
        num = (ds[..., None] * (cz - cbar)).sum(axis=1)
        den = (ds * (s - sbar)).sum(axis=1, keepdims=True)
        return num / den


def estimate_beat_frequency(lateral: np.ndarray, fps: float) -> float:
    """Dominant frequency (Hz) of lateral-displacement signals ``(F, ...)`` (NaN -> 0), DC excluded.

    The power spectra of all signals (e.g. every proximal arc point and axis) are summed. The
    spectral resolution is ``fps / F``; rolling of the cell shifts lab-frame peaks by the roll
    frequency, so pass the beat frequency when it is known.
    """
    lateral = lateral.reshape(len(lateral), -1)
    with warnings.catch_warnings():  # all-NaN columns (arc points never seen) -> 0
        warnings.simplefilter("ignore", RuntimeWarning)
        x = np.nan_to_num(lateral - np.nanmean(lateral, axis=0))
    power = (np.abs(np.fft.rfft(x, axis=0)) ** 2).sum(axis=1)
    freq = np.fft.rfftfreq(len(x), 1.0 / fps)
    if len(freq) < 3:
        return np.nan
    k = 1 + int(np.argmax(power[1:]))
    return float(freq[k])


def head_frame_from_centreline(arc: np.ndarray, c: np.ndarray, fps: float, *, beat_frequency_hz: float | None = None,
                               proximal_length_um: float = 5.0, beat_plane_length_um: float = 20.0
                               ) -> dict[str, Any]:
    """Head point, xi3 and xi1 per frame from a centreline ``c`` (F, P, 3) sampled at ``arc`` (P,) um.

    Returns a dict with ``head`` (F, 3), ``e3`` (F, 3), ``e1`` (F, 3) (NaN where undetermined),
    ``beat_frequency_hz`` (given or estimated) and ``window_frames``.
    """
    s = arc - arc[0]
    valid = np.isfinite(c).all(axis=2)
    head: np.ndarray = np.where(valid[:, :1, None], c[:, :1, :], np.nan)[:, 0, :]
    prox = (s <= proximal_length_um + 1e-9)[None, :] & valid
    e3 = _slope(s[None, :], c, prox.astype(float))
    e3[prox.sum(axis=1) < 3] = np.nan
    e3 /= np.linalg.norm(e3, axis=1, keepdims=True)
    rel = c - head[:, None, :]
    along = np.einsum("fpk,fk->fp", rel, e3)
    lat = rel - along[..., None] * e3[:, None, :]
    use = (valid & (s > 0)[None, :] & (s <= beat_plane_length_um + 1e-9)[None, :]
           & (np.isfinite(e3).all(axis=1) & np.isfinite(head).all(axis=1))[:, None])
    lat = np.where(use[..., None], lat, 0.0)
    if beat_frequency_hz is None:
        beat_frequency_hz = estimate_beat_frequency(np.where(use[..., None], lat, np.nan), fps)
    window = int(round(fps / beat_frequency_hz)) if np.isfinite(beat_frequency_hz) and beat_frequency_hz > 0 else len(c)
    window = max(1, min(window, len(c)))
    scatter = np.einsum("fpi,fpj->fij", lat, lat)
    pooled = uniform_filter1d(scatter, size=window, axis=0, mode="nearest")
    _, vecs = np.linalg.eigh(pooled)
    v = vecs[:, :, -1]
    e1 = v - np.einsum("fk,fk->f", v, e3)[:, None] * e3
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    good = np.flatnonzero(np.isfinite(e1).all(axis=1) & (use.sum(axis=1) > 0))
    if len(good):
        mean_lat = lat[good[:window]].sum(axis=(0, 1))
        sign = 1.0 if mean_lat @ e1[good[0]] >= 0 else -1.0
        flips = np.concatenate([[sign], np.sign(np.einsum("fk,fk->f", e1[good[1:]], e1[good[:-1]]))])
        e1[good] *= np.cumprod(np.where(flips == 0, 1.0, flips))[:, None]
    bad = np.ones(len(c), bool)
    bad[good] = False
    e1[bad] = np.nan
    return {"head": head, "e3": e3, "e1": e1, "beat_frequency_hz": float(beat_frequency_hz), "window_frames": window}


def read_spermq(path: str | Path, *, fps: float | None = None, beat_frequency_hz: float | None = None,
                proximal_length_um: float = 5.0, beat_plane_length_um: float = 20.0,
                head_offset_um: float = 0.0, smooth_frames: int | None = None, track_id: str | None = None) -> Tracks:
    """Read a SpermQ-MF export (any of its three files) into a head track with full orientation.

    Parameters
    ----------
    path : str or Path
        ``<name>_coordX.txt`` (or Y/Z); the other two are found next to it.
    fps : float
        Frames per second (the files hold frame indices only). Required.
    beat_frequency_hz : float, optional
        Beat frequency for the one-beat xi1 window; estimated from the data when None.
    proximal_length_um : float
        Arc length from the head end over which xi3 is fitted (um).
    beat_plane_length_um : float
        Arc length of proximal flagellum whose lateral displacement defines xi1 (um).
    head_offset_um : float
        Report the head point this far from arc 0 along -xi3 (um); 0 = the arc-0 point.
    smooth_frames : int, optional
        Savitzky-Golay window (frames, odd, order 2) for the head position; None = no smoothing.
    track_id : str, optional
        Track name; default the export's name.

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
    frame_info = head_frame_from_centreline(arc, c, fps, beat_frequency_hz=beat_frequency_hz,
                                            proximal_length_um=proximal_length_um,
                                            beat_plane_length_um=beat_plane_length_um)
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
                             f"fewer than 3 centreline points within {proximal_length_um} um of the head: no xi3"),
                            (np.isfinite(e3).all(axis=1) & np.isfinite(head).all(axis=1) & ~np.isfinite(e1).all(axis=1),
                             "no_beat_plane",
                             "no lateral displacement to define xi1: orientation e3 only")]:
        if mask.any():
            problems.append(Problem.for_rows(kind, why, np.flatnonzero(mask), severity="warning",
                                             file=str(files["X"]), track_id=name))
    raw = pd.DataFrame({"track_id": name, "t": t, "x": head[:, 0], "y": head[:, 1], "z": head[:, 2]})
    raw[E3_COLUMNS] = e3
    raw[E1_COLUMNS] = e1
    raw["_row"] = np.arange(len(raw))
    meta = {"fps": float(fps), "source_units": {"length": "um", "time": "frame"},
            "spermq": {"files": [p.name for p in files.values()], "proximal_length_um": proximal_length_um,
                       "beat_plane_length_um": beat_plane_length_um, "head_offset_um": head_offset_um,
                       "smooth_frames": smooth_frames, "beat_window_frames": frame_info["window_frames"],
                       "beat_frequency_hz_used": frame_info["beat_frequency_hz"],
                       "beat_frequency_source": "given" if beat_frequency_hz else "estimated"}}
    if beat_frequency_hz:
        meta["beat_frequency_hz"] = float(beat_frequency_hz)
    tracks = finalize_tracks(raw, meta, problems, file=str(files["X"]), source_format="spermq-mf",
                             length_unit="um", time_unit="s", fps=fps)
    F, P = c.shape[:2]
    cl = pd.DataFrame({"track_id": name, "t": np.repeat(t, P), "s": np.tile(arc - arc[0], F),
                       "x": c[:, :, 0].ravel(), "y": c[:, :, 1].ravel(), "z": c[:, :, 2].ravel()})
    tracks.centreline = cl[np.isfinite(cl[["x", "y", "z"]].to_numpy()).all(axis=1)].reset_index(drop=True)
    return tracks
