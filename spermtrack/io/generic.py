"""Generic delimited tables (CSV, TSV, semicolon) and DataFrames with a column mapping.

A mapping names the source column for each canonical column, e.g.
``{"track_id": "Cell", "frame": "Slice", "x": "PosX", "y": "PosY", "z": "PosZ"}``
(CLI ``--map track_id=Cell,frame=Slice,x=PosX,y=PosY,z=PosZ``). Columns that are not
mapped are found by name (case-insensitive; ``x [um]``-style unit suffixes are understood),
including the aliases in :data:`ALIASES`.

Units: ``units`` (length: um, nm, mm, px with ``pixel_size_um``) and ``time_units`` (s, ms,
frame) apply to every column; when not given, a unit in a header (``PosX (mm)``) is used, per
column (different units in one file are converted and reported as ``mixed_units``), else um and s.
Time comes from ``t`` or, without a time column, from ``frame / fps``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..problems import Problem
from ..schema import track_columns
from ..tracks import Tracks
from .delimited import decode, read_table
from .finalize import finalize_tracks
from .units import LENGTH_UM, PIXEL_NAMES, length_factor, normalise_unit, split_header_unit

#: Extra names recognised for canonical columns (lower case) when no mapping is given.
ALIASES = {
    "track_id": ["track_id", "track", "trackid", "track id", "particle", "cell", "cell_id", "id"],
    "t": ["t", "time", "time_s", "timestamp"],
    "frame": ["frame", "frames", "frame_id", "slice"],
    "x": ["x", "posx", "position_x", "x_um"],
    "y": ["y", "posy", "position_y", "y_um"],
    "z": ["z", "posz", "position_z", "z_um"],
}
TARGETS = track_columns() + ["frame"]


def parse_map(mapping: str | dict | None) -> dict[str, str]:
    """``"x=PosX,y=PosY"`` or a dict -> ``{canonical: source}`` (checked against canonical names)."""
    if mapping is None or mapping == "":
        return {}
    if isinstance(mapping, str):
        pairs = {}
        for item in mapping.split(","):
            if not item.strip():
                continue
            if "=" not in item:
                raise ValueError(f"column mapping item {item!r} is not of the form canonical=source (e.g. x=PosX)")
            k, v = item.split("=", 1)
            pairs[k.strip()] = v.strip()
        mapping = pairs
    unknown = sorted(set(mapping) - set(TARGETS))
    if unknown:
        raise ValueError(f"column mapping names unknown canonical column(s) {unknown}; known: {TARGETS}")
    return dict(mapping)


def resolve_columns(columns: list[str], mapping: dict[str, str], where: str = "") -> tuple[dict[str, str], dict[str, str]]:
    """Source column for each canonical column, and the unit found in each source header.

    Returns ``(canonical -> source column, source column -> header unit)``.
    """
    bare = {c: split_header_unit(c) for c in columns}
    chosen: dict[str, str] = {}
    for canon, src in mapping.items():
        hits = [c for c in columns if c == src] or [c for c in columns if bare[c][0] == src] \
            or [c for c in columns if bare[c][0].lower() == src.lower()]
        if not hits:
            raise ValueError(f"{where}mapped column {src!r} (for {canon}) not found; columns are {list(columns)}")
        chosen[canon] = hits[0]
    used = set(chosen.values())
    for canon in TARGETS:
        if canon in chosen:
            continue
        names = ALIASES.get(canon, [canon])
        for c in columns:
            if c not in used and bare[c][0].lower() in names:
                chosen[canon] = c
                used.add(c)
                break
    units = {c: u for c, (_, u) in bare.items() if u}
    return chosen, units


def _unit_key(unit: str) -> str | float | None:
    """Comparable form of a length unit: um per unit, or "px"."""
    u = normalise_unit(unit)
    if u is None:
        return None
    return "px" if u in PIXEL_NAMES else LENGTH_UM.get(u, u)


def read_text(path: Path) -> str:
    """File text: UTF-8, falling back to Latin-1 (many instrument exports)."""
    return decode(path.read_bytes())[0]


def from_dataframe(df: pd.DataFrame, *, map: str | dict | None = None, fps: float | None = None,
                   units: str | None = None, time_units: str | None = None, pixel_size_um: float | None = None,
                   track_id: str | None = None, head_axis_forward: bool = False, meta: dict | None = None,
                   file: str | None = None, source_format: str = "generic",
                   problems: list[Problem] | None = None, source_rows: np.ndarray | None = None) -> Tracks:
    """Canonical :class:`Tracks` from any DataFrame with a column mapping (for notebooks).

    Parameters
    ----------
    df : DataFrame
        One row per track per sample.
    map : dict or str, optional
        ``{canonical: source column}`` or ``"x=PosX,y=PosY"``.
    fps : float, optional
        Frames per second; required when time comes from a frame column.
    units : str, optional
        Length unit of the positions (``um``, ``nm``, ``mm``, ``px``); default: header units or um.
    time_units : str, optional
        Unit of the time column (``s``, ``ms``, ``frame``); default: header unit or s.
    pixel_size_um : float, optional
        um per pixel when ``units="px"``.
    track_id : str, optional
        Track name for a table without a track column (one track); default the file stem or ``"0"``.
    head_axis_forward : bool
        Orientation columns give the head axis pointing forward: flip (recorded in the sidecar).
    source_rows : array, optional
        Source data-row number of each row of ``df`` (for problem reports); default ``0..n-1``.

    Returns
    -------
    Tracks
        Positions in um, time in s; problems (unused rows, repairs, units) in ``.problems``.
    """
    where = f"{file}: " if file else ""
    problems = list(problems or [])
    chosen, header_units = resolve_columns([str(c) for c in df.columns], parse_map(map), where)
    df = df.rename(columns=str)
    raw = pd.DataFrame({canon: df[src].to_numpy() for canon, src in chosen.items()})
    raw["_row"] = np.arange(len(df)) if source_rows is None else np.asarray(source_rows)
    if "track_id" not in raw.columns:
        name = track_id or (Path(file).stem if file else "0")
        raw["track_id"] = name
        problems.append(Problem("single_track", f"no track column: all rows are one track {name!r}",
                                severity="info", file=file))
    if "t" not in raw.columns and "frame" not in raw.columns:
        raise ValueError(f"{where}no time column: map t=COLUMN (time) or frame=COLUMN (with fps); "
                         f"columns are {list(df.columns)}")
    src_units = {}
    pos = [c for c in ("x", "y", "z") if c in chosen]
    head_len = {c: header_units.get(chosen[c]) for c in pos}
    if units is None:
        declared = {c: u for c, u in head_len.items() if u}
        if len(set(declared.values())) > 1:
            problems.append(Problem("mixed_units", f"position columns have different units {declared}: each "
                                    "converted to um", severity="warning", file=file))
        for c in pos:
            f = length_factor(head_len[c], pixel_size_um, where=where)
            if f != 1.0:  # convert numbers, keep bad cells as they are so finalize reports them
                num = pd.to_numeric(raw[c], errors="coerce")
                raw[c] = (num * f).astype(object).where(num.notna(), raw[c])
        src_units["length"] = declared if len(set(declared.values())) > 1 else (next(iter(declared.values()), "um"))
        length_unit = "um"
    else:
        for c, u in head_len.items():
            if u and _unit_key(u) != _unit_key(units):
                problems.append(Problem("unit_conflict", f"header of {chosen[c]!r} says {u}, but units={units!r} "
                                        "was given: using the given unit", severity="warning", file=file, column=c))
        length_unit = units
    if time_units is None and "t" in chosen:
        time_units = header_units.get(chosen["t"])
    meta = dict(meta or {})
    if src_units:
        meta["source_units"] = src_units
    meta.setdefault("provenance", {})["column_map"] = chosen
    tracks = finalize_tracks(raw, meta, problems, file=file, source_format=source_format,
                             length_unit=length_unit, pixel_size_um=pixel_size_um,
                             time_unit=time_units or "s", fps=fps, head_axis_forward=head_axis_forward)
    return tracks


def read_generic(path: str | Path, *, sep: str | None = None, decimal: str | None = None,
                 header_rows: int = 0, **options) -> Tracks:
    """Read a delimited text table (CSV/TSV/semicolon; UTF-8 or Latin-1) with a column mapping.

    ``sep`` and ``decimal`` are detected when not given; ``header_rows`` skips that many lines
    above the column names. Other options as :func:`from_dataframe`.
    """
    path = Path(path)
    problems = list(options.pop("problems", None) or [])
    df = read_table(path, sep=sep, decimal=decimal, skiprows=header_rows, dtype=str, text_columns=None,
                    problems=problems)
    rows = df.pop("_row").to_numpy() if "_row" in df.columns else None
    if df.attrs.get("decimal") == ",":  # decimal commas in every column but the track ids (kept as written)
        chosen, _ = resolve_columns([str(c) for c in df.columns], parse_map(options.get("map")), f"{path}: ")
        for c in df.columns:
            if str(c) != chosen.get("track_id") and pd.api.types.is_string_dtype(df[c]):
                df[c] = df[c].str.replace(",", ".", regex=False)
    return from_dataframe(df, file=str(path), problems=problems, source_rows=rows, **options)
