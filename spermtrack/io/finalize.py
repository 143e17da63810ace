"""The last step of every importer: raw columns -> canonical :class:`~spermtrack.Tracks`.

An importer builds a DataFrame with canonical column names (``track_id``, ``t`` or
``frame``, ``x y [z]``, optional orientation) in the *source* units, plus a ``_row`` column
holding each row's 0-based data-row number in the source file. :func:`finalize_tracks` then

1. converts lengths to um and time to s (``length_unit``, ``pixel_size_um``, ``time_unit``,
   ``fps``, each refused unless finite and > 0; time from ``frame / fps`` when there is no
   time column);
2. turns non-numeric cells into NaN and reports them; infinite cells and magnitudes beyond
   :data:`spermtrack.limits.MAX_ABS_VALUE` likewise (``non_finite``, ``out_of_limits``);
3. keeps track ids exactly as written (only empty cells are missing) and reports look-alike
   ids (``ambiguous_track_id``);
4. removes rows that lack a required value (track, time, x, y) and reports them per track;
5. sorts by track and time (reported as info when the source was not sorted) and reports
   repeated times (``duplicate_time``, rows kept);
6. repairs orientation (:mod:`spermtrack.io.repair`) and, with ``head_axis_forward``, flips it.

Nothing is dropped silently: every removed or changed row is in ``Tracks.problems``.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..limits import MAX_ABS_VALUE, positive_finite
from ..orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS
from ..problems import Problem
from ..schema import required_columns, track_columns
from ..tracks import Tracks, in_track_order
from .repair import flip_head_axis, repair_directors, repair_quaternions
from .units import length_factor, normalise_unit, time_factor

NUMERIC = [c for c in track_columns() if c != "track_id"]
E2_TMP = ["_e2x", "_e2y", "_e2z"]


def parse_numbers(raw: pd.Series) -> pd.Series:
    """Text cells -> float64, NaN where a cell is not a number.

    ``pandas.to_numeric`` finds the cells that are numbers, but before pandas 3 its parser is not
    correctly rounded (the last digit of a 17-digit number may differ from the CSV reader's), so
    those cells are parsed again by numpy (correctly rounded): a column read as text because of
    one bad cell gets the same numbers as a clean one.
    """
    num = pd.to_numeric(raw, errors="coerce").astype("float64")
    ok = num.notna().to_numpy()
    if ok.any():
        try:
            num[ok] = raw[ok].astype(str).str.strip().to_numpy().astype(float)
        except ValueError:  # a cell pandas reads as a number but numpy does not (e.g. a boolean): keep pandas'
            pass
    return num


def rows_of(df: pd.DataFrame, mask) -> np.ndarray:
    """Source row numbers of the rows selected by ``mask``."""
    mask = np.asarray(mask, bool)
    return df["_row"].to_numpy()[mask] if "_row" in df.columns else np.flatnonzero(mask)


def report_rows(problems: list[Problem], df: pd.DataFrame, mask, kind: str, message: str, *,
                severity: str = "error", file: str | None = None, column: str | None = None) -> None:
    """Append one Problem per track for the rows selected by ``mask``."""
    mask = np.asarray(mask, bool)
    if not mask.any():
        return
    rows = rows_of(df, mask)
    tids = df["track_id"].to_numpy(dtype=object)[mask] if "track_id" in df.columns else np.full(mask.sum(), None)
    keys = np.array(["" if pd.isna(v) else str(v) for v in tids], dtype=object)
    for key in pd.unique(keys):
        problems.append(Problem.for_rows(kind, message, rows[keys == key], severity=severity, file=file,
                                         track_id=key or None, column=column))


def _id_text(v) -> str | None:
    """A track id cell as text, exactly as written; None when the cell is empty."""
    if v is None or (isinstance(v, float) and np.isnan(v)) or v is pd.NA or v is pd.NaT:
        return None
    text = v if isinstance(v, str) else str(v)
    return text if text.strip() else None


def rows_reordered(file: str | None) -> Problem:
    """The note that the rows were sorted by track and time on import."""
    return Problem("rows_reordered", "rows were not sorted by track and time; sorted on import", severity="info",
                   file=file)


def lookalike_ids(texts, file: str | None) -> list[Problem]:
    """``ambiguous_track_id`` warnings for ids that differ only in blanks or in how a number is written."""
    looks: dict[str, list[str]] = {}
    for t in dict.fromkeys(t for t in texts if t is not None):
        looks.setdefault(_id_key(t), []).append(t)
    return [Problem("ambiguous_track_id", f"track ids {same!r} differ only in blanks or in how a number "
                    "is written: kept as distinct tracks (ids are used exactly as written)",
                    severity="warning", file=file, column="track_id")
            for same in looks.values() if len(same) > 1]


def _clean_track_ids(df: pd.DataFrame, problems: list[Problem], file: str | None,
                     check_lookalikes: bool = True) -> pd.DataFrame:
    """Track ids as text exactly as written; empty ones removed (reported); look-alikes reported.

    Only an empty (or all-blank) cell is a missing id: ``NA``, ``null``, ``None``, ``nan`` are
    ids. Ids that differ only in surrounding blanks or in how a number is written (``a`` and
    ``" a"``, ``1`` and ``1.0``) stay distinct tracks, with an ``ambiguous_track_id`` warning,
    checked here, before the rows are grouped into tracks.
    """
    codes, uniques = pd.factorize(df["track_id"], use_na_sentinel=True)
    texts = [_id_text(v) for v in uniques]
    usable = np.array([t is not None for t in texts] + [False], bool)  # last entry: the NA sentinel (-1)
    no_tid = ~usable[np.where(codes < 0, len(texts), codes)]
    if no_tid.any():
        report_rows(problems, df.assign(track_id=None), no_tid, "missing_track_id",
                    "row has no track identifier: not used", file=file, column="track_id")
        df = df[~no_tid].copy()
    if not (pd.api.types.is_string_dtype(df["track_id"]) and not pd.api.types.is_object_dtype(df["track_id"])):
        # distinct cells can give one text (e.g. 1 and "1" in an object column): grouped by text, as written
        names = np.array(texts + [None], dtype=object)
        df["track_id"] = pd.Series(names[codes[~no_tid]], index=df.index, dtype="str")
    if check_lookalikes:
        problems.extend(lookalike_ids(texts, file))
    return df


def _id_key(text: str) -> str:
    s = text.strip()
    try:
        f = float(s)
    except ValueError:
        return s
    return repr(f) if np.isfinite(f) else s


def _refuse_unusable_numbers(df: pd.DataFrame, problems: list[Problem], file: str | None) -> None:
    """Infinite cells and magnitudes beyond :data:`~spermtrack.limits.MAX_ABS_VALUE`: reported, set to NaN."""
    for col in [c for c in NUMERIC if c in df.columns]:
        v = df[col].to_numpy(float)
        inf = np.isinf(v)
        report_rows(problems, df, inf, "non_finite", f"infinite value in column {col!r}: treated as empty",
                    file=file, column=col)
        big = np.zeros(len(v), bool)
        bound = MAX_ABS_VALUE.get(col)
        if bound is not None:
            with np.errstate(invalid="ignore"):
                big = ~inf & (np.abs(v) > bound)
            report_rows(problems, df, big, "out_of_limits", f"|{col}| larger than {bound:g} (um or s; beyond it "
                        "the analyses overflow): treated as empty", file=file, column=col)
        if inf.any() or big.any():
            df[col] = np.where(inf | big, np.nan, v)


def finalize_tracks(df: pd.DataFrame, meta: dict, problems: list[Problem] | None = None, *,
                    file: str | None = None, source_format: str,
                    length_unit: str | None = "um", pixel_size_um: float | None = None,
                    time_unit: str | None = "s", fps: float | None = None,
                    head_axis_forward: bool = False, e2: np.ndarray | None = None,
                    keep_columns: list[str] | None = None, canonical_units: bool = False,
                    check_lookalike_ids: bool = True) -> Tracks:
    """Convert an importer's raw table (source units) into canonical :class:`Tracks`.

    Parameters
    ----------
    df : DataFrame
        Canonical column names in source units, optional ``frame`` and ``_row``.
    meta : dict
        Sidecar metadata gathered by the importer (kept; units and provenance added).
    length_unit : str
        Unit of ``x y z`` in the source (``um``, ``nm``, ``mm``, ``px`` ...).
    pixel_size_um : float, optional
        um per pixel, needed when ``length_unit`` is ``px``.
    time_unit : str
        Unit of ``t`` (``s``, ``ms``, ``frame``).
    fps : float, optional
        Frames per second; needed for ``frame`` times; stored in the sidecar.
    head_axis_forward : bool
        The source's head axis points forward (towards the head tip): flip to the spermtrack
        convention and record ``head_axis_convention = "forward_flipped"``.
    e2 : array (n, 3), optional
        A third director given by the source (checked for right-handedness, then discarded).
    keep_columns : list of str, optional
        Extra source columns to keep after the canonical ones.
    canonical_units : bool
        The table is already canonical (um/s, or L/beat for simulations, as ``meta["units"]``
        says): no conversion, the sidecar's units are kept.
    check_lookalike_ids : bool
        Report look-alike track ids (``ambiguous_track_id``); off for one partition of a
        streamed file, whose ids are checked all together (:func:`spermtrack.io.iter_tracks`).
    """
    problems = list(problems or [])
    where = f"{file}: " if file else ""
    df = df.copy(deep=False)  # copy-on-write (pandas >= 3): columns are copied only when changed
    if "_row" not in df.columns:
        df["_row"] = np.arange(len(df))
    if e2 is not None:  # travels with its rows through removal and sorting
        df[E2_TMP] = np.asarray(e2, float)
    if "track_id" not in df.columns:
        raise ValueError(f"{where}no track identifier column (map one with track_id=COLUMN)")
    for col in ("x", "y"):
        if col not in df.columns:
            raise ValueError(f"{where}required column {col!r} is missing (map one with {col}=COLUMN)")
    for group in (QUAT_COLUMNS, E3_COLUMNS, E1_COLUMNS):
        present = [c for c in group if c in df.columns]
        if present and len(present) < len(group):
            raise ValueError(f"{where}orientation columns {present} given without {sorted(set(group) - set(present))}")
    fps = positive_finite(meta.get("fps") if fps is None else fps, "fps (frame rate)", where)
    pixel_size_um = positive_finite(pixel_size_um, "pixel_size_um", where)
    if len(df) == 0:
        problems.append(Problem("no_rows", "the table has no data rows (header only?)", file=file))
    if "t" not in df.columns:
        if "frame" not in df.columns:
            raise ValueError(f"{where}no time column: map t=COLUMN or frame=COLUMN (with fps)")
        if fps is None:
            raise ValueError(f"{where}time comes from the frame column: give the frame rate (fps=..., CLI --fps)")
        df["t"] = pd.to_numeric(df["frame"], errors="coerce")
        bad = df["t"].isna().to_numpy() & df["frame"].notna().to_numpy()
        report_rows(problems, df, bad, "not_a_number", "non-numeric value in column 'frame'", file=file, column="frame")
        time_unit = "frame"
    # non-numeric cells -> NaN, reported (empty cells are NaN already)
    for col in [c for c in NUMERIC if c in df.columns]:
        raw = df[col]
        if pd.api.types.is_numeric_dtype(raw):  # nothing to coerce: skip the (slow) text checks
            num, bad = raw, np.zeros(len(raw), bool)
        else:
            num = parse_numbers(raw)
            bad = num.isna().to_numpy() & raw.notna().to_numpy()
            if bad.any():  # only cells that failed to parse are looked at as text
                bad[bad] = (raw[bad].astype(str).str.strip() != "").to_numpy()
        report_rows(problems, df, bad, "not_a_number", f"non-numeric value in column {col!r}", file=file, column=col)
        if num.dtype != np.float64 or num is not raw:
            df[col] = num.astype("float64")
    lf = 1.0 if canonical_units else length_factor(length_unit, pixel_size_um, where=where)
    tf = 1.0 if canonical_units else time_factor(time_unit, fps, where=where)
    for col in ("x", "y", "z"):
        if col in df.columns and lf != 1.0:
            df[col] = df[col] * lf
    if tf != 1.0:
        df["t"] = df["t"] * tf
    _refuse_unusable_numbers(df, problems, file)
    # rows without a required value cannot be used: removed and reported
    df = _clean_track_ids(df, problems, file, check_lookalike_ids)
    missing = np.zeros(len(df), bool)
    for col in [c for c in required_columns() if c != "track_id"]:
        m = df[col].isna().to_numpy()
        report_rows(problems, df, m & ~missing, "missing_value", f"empty/NaN {col!r}: row not used", file=file, column=col)
        missing |= m
    df = df[~missing]
    # order (before orientation: sign continuity runs in time order); ids coded in sorted order
    codes = pd.factorize(df["track_id"], sort=True)[0]
    t = df["t"].to_numpy(float)
    if not in_track_order(codes, t):
        problems.append(rows_reordered(file))
        order = np.lexsort((t, codes))  # stable: repeated times keep the order of the file
        df, codes, t = df.iloc[order], codes[order], t[order]
    dup = np.r_[False, (codes[1:] == codes[:-1]) & (t[1:] == t[:-1])]
    report_rows(problems, df, dup, "duplicate_time", "time repeats within the track (rows kept as written; "
                "analyses need increasing times)", file=file, column="t")
    # orientation
    df = repair_quaternions(df, problems, file, track_codes=codes)
    df = repair_directors(df, problems, file, e2=df[E2_TMP].to_numpy(float, copy=True) if e2 is not None else None)
    if head_axis_forward:
        df = flip_head_axis(df)
    canon = [c for c in track_columns() if c in df.columns]
    extra = [c for c in (keep_columns or []) if c in df.columns and c not in canon]
    out = df[canon + extra].reset_index(drop=True)
    meta = dict(meta)
    if canonical_units:
        meta.setdefault("source_format", source_format)
    else:
        meta["source_format"] = source_format
    if file:
        meta.setdefault("source_file", str(file))
    if not canonical_units:
        meta["units"] = {"length": "um", "time": "s"}
        src_units = dict(meta.get("source_units") or {})
        src_units.setdefault("length", normalise_unit(length_unit) or "um")
        src_units.setdefault("time", normalise_unit(time_unit) or "s")
        if pixel_size_um is not None:
            src_units.setdefault("pixel_size_um", float(pixel_size_um))
        meta["source_units"] = src_units
    if fps is not None:
        meta["fps"] = float(fps)
    if any(c in out.columns for c in QUAT_COLUMNS + E3_COLUMNS):
        meta["head_axis_convention"] = "forward_flipped" if head_axis_forward else meta.get(
            "head_axis_convention", "towards_flagellum")
    return Tracks(out, meta, problems)
