"""TrackMate "Spots" CSV export (1 to 4 header rows: keys, names, short names, units).

The first line holds the feature keys (``LABEL, ID, TRACK_ID, ..., POSITION_X, POSITION_Y,
POSITION_Z, POSITION_T, FRAME``); TrackMate 7+ adds rows of names, short names and units. The
header rows are recognised by content (a non-numeric ``FRAME`` cell), the units row by its
length unit under ``POSITION_X``. Time is ``POSITION_T`` in the file's time unit (``frame``:
``FRAME / fps``); without a units row positions are taken as um and time as s (reported).
Spots with an empty ``TRACK_ID`` (not linked into a track) are reported and not used.
"""
from __future__ import annotations

import io as _io
from pathlib import Path

import numpy as np
import pandas as pd

from ..problems import Problem
from ..tracks import Tracks
from .finalize import finalize_tracks, report_rows
from .generic import read_text
from .units import FRAME_NAMES, TIME_S, is_length_unit, length_factor, normalise_unit

KEYS = {"TRACK_ID": "track_id", "POSITION_X": "x", "POSITION_Y": "y", "POSITION_Z": "z",
        "POSITION_T": "t", "FRAME": "frame"}


def looks_like_trackmate_csv(first_line: str) -> bool:
    return "TRACK_ID" in first_line and "POSITION_X" in first_line


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_trackmate_csv(path: str | Path, *, fps: float | None = None, units: str | None = None,
                       pixel_size_um: float | None = None, head_axis_forward: bool = False) -> Tracks:
    """Read a TrackMate spots table.

    Parameters
    ----------
    fps : float, optional
        Frames per second; used for time when the file's time unit is frames (or unknown).
    units : str, optional
        Override the length unit (``um``, ``px`` with ``pixel_size_um`` ...).
    """
    path = Path(path)
    where = f"{path}: "
    text = read_text(path)
    lines = text.splitlines()
    if not lines or not looks_like_trackmate_csv(lines[0]):
        raise ValueError(f"{where}not a TrackMate spots CSV (first line lacks TRACK_ID and POSITION_X)")
    first = pd.read_csv(_io.StringIO(lines[0]), header=None, dtype=str).iloc[0]
    keys = [str(k).strip() for k in first]
    missing = [k for k in ("TRACK_ID", "POSITION_X", "POSITION_Y") if k not in keys]
    if missing:
        raise ValueError(f"{where}TrackMate columns missing: {missing}")
    probe = "FRAME" if "FRAME" in keys else "POSITION_X"
    table = pd.read_csv(_io.StringIO(text), header=None, skiprows=1, dtype=str, keep_default_na=False,
                        names=keys, skip_blank_lines=True)
    n_header = 0
    while n_header < min(3, len(table)) and not _is_number(str(table[probe].iloc[n_header]).strip()):
        n_header += 1
    header = table.iloc[:n_header]
    data = table.iloc[n_header:].reset_index(drop=True)
    units_row = None
    for _, row in header.iterrows():
        if is_length_unit(row["POSITION_X"]):
            units_row = row
    length_unit = normalise_unit(units_row["POSITION_X"]) if units_row is not None else None
    time_unit = normalise_unit(units_row["POSITION_T"]) if units_row is not None and "POSITION_T" in keys else None
    problems: list[Problem] = []
    if units_row is None and units is None:
        problems.append(Problem("units_assumed", f"no units row ({n_header + 1} header rows): positions taken as um",
                                severity="info", file=str(path)))
    raw = pd.DataFrame({KEYS[k]: data[k].replace("", np.nan) for k in keys if k in KEYS})
    raw["_row"] = np.arange(len(raw))
    if units_row is not None and units is None:
        pos_units = {KEYS[k]: normalise_unit(units_row[k]) for k in ("POSITION_X", "POSITION_Y", "POSITION_Z") if k in keys}
        if len(set(pos_units.values())) > 1:
            problems.append(Problem("mixed_units", f"position columns have different units {pos_units}: each "
                                    "converted to um", severity="warning", file=str(path)))
            for c, u in pos_units.items():
                raw[c] = pd.to_numeric(raw[c], errors="coerce") * length_factor(u, pixel_size_um, where=where)
            length_unit = "um"
    unlinked = raw["track_id"].isna().to_numpy()
    report_rows(problems, raw.assign(track_id=None), unlinked, "unlinked_spot",
                "spot not linked into a track (empty TRACK_ID): not used", file=str(path), column="TRACK_ID")
    raw = raw[~unlinked]
    # time: POSITION_T in its unit; frames (or no usable T) -> FRAME / fps
    if time_unit in FRAME_NAMES or (time_unit is None and fps is not None) or "t" not in raw.columns:
        raw = raw.drop(columns=["t"], errors="ignore")
        t_unit = "frame"
    else:
        if time_unit is None:
            problems.append(Problem("units_assumed", "no units row: POSITION_T taken as seconds (give fps to use "
                                    "FRAME / fps instead)", severity="info", file=str(path)))
        elif time_unit not in TIME_S:
            raise ValueError(f"{where}unknown time unit {time_unit!r} in the units row")
        t_unit = time_unit or "s"
        raw = raw.drop(columns=["frame"], errors="ignore")
    meta = {"source_units": {"header_rows": n_header + 1}}
    return finalize_tracks(raw, meta, problems, file=str(path), source_format="trackmate-csv",
                           length_unit=units or length_unit or "um", pixel_size_um=pixel_size_um,
                           time_unit=t_unit, fps=fps, head_axis_forward=head_axis_forward)
