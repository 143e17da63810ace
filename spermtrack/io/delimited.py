"""Delimited text tables for the importers: encoding, delimiter and decimal mark, bad lines.

* Encoding: UTF-8 (with or without BOM), falling back to Latin-1 (many instrument exports);
  the fallback is reported (``encoding``, info).
* Delimiter (``,`` ``;`` tab) and decimal mark (``.`` or ``,`` with ``;``/tab) are detected from
  the first lines when not given.
* A line the CSV parser cannot read (an unterminated quote, more fields than the header) does
  not refuse the whole file: the table is read line by line, the bad lines are reported per
  line (``unparseable_row``, with the 0-based data-row number) and the others are kept.
  Their source row numbers travel in a ``_row`` column.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..problems import Problem

try:  # pandas' own list of cells read as missing by default
    from pandas._libs.parsers import STR_NA_VALUES as _PANDAS_NA
except ImportError:  # pragma: no cover - depends on the pandas version
    _PANDAS_NA = {"", "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan", "1.#IND", "1.#QNAN",
                  "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan", "null"}
#: cells read as missing in number columns; in text columns (track ids) only the empty cell is missing
NUMBER_NA = sorted(_PANDAS_NA)


def decode(raw: bytes) -> tuple[str, str]:
    """``(text, encoding)``: UTF-8 (BOM removed), else Latin-1 (never fails)."""
    try:
        return raw.decode("utf-8-sig"), "utf-8"
    except UnicodeDecodeError:
        return raw.decode("latin-1"), "latin-1"


def sniff(text: str, suffix: str = "") -> tuple[str, str]:
    """Delimiter and decimal mark from the first lines of ``text``."""
    lines = [ln for ln in text.splitlines()[:20] if ln.strip()]
    head = lines[0] if lines else ""
    if suffix in (".tsv", ".tab") or "\t" in head:
        sep = "\t"
    elif head.count(";") > head.count(","):
        sep = ";"
    else:
        sep = ","
    body = "\n".join(lines[1:])
    decimal = "," if sep != "," and any(ch.isdigit() for ch in body) and \
        pd.Series(body.replace(sep, " ").split()).str.fullmatch(r"-?\d+,\d+").any() else "."
    return sep, decimal


def header_names(path: str | Path, skiprows: int = 0) -> list[str]:
    """Column names of a delimited file (first line after ``skiprows``), stripped; reads at most 64 KiB."""
    with open(path, "rb") as fh:
        head, _ = decode(fh.read(65536))
    lines = [ln for ln in head.splitlines()[skiprows:] if ln.strip()]
    if not lines:
        return []
    sep, _ = sniff("\n".join(lines[:21]), Path(path).suffix.lower())
    return [h.strip() for h in next(csv.reader([lines[0]], delimiter=sep))]


def lines_table(text: str, sep: str, *, names: list[str] | None = None, skiprows: int = 0,
                file: str | None = None, problems: list[Problem] | None = None, row_offset: int = 0) -> pd.DataFrame:
    """All-text table from lines parsed one at a time; unreadable lines reported and left out.

    The first line (after ``skiprows``) holds the column names unless ``names`` are given.
    Bad lines are reported as data rows ``i - row_offset`` (``i`` counting the non-blank lines
    after the header). Empty cells are NaN; the ``_row`` column holds ``i - row_offset``.
    """
    lines = [ln for ln in text.splitlines()[skiprows:] if ln.strip()]
    if names is None:
        if not lines:
            return pd.DataFrame()
        names = [h.strip() for h in next(csv.reader([lines[0]], delimiter=sep))]
        lines = lines[1:]
    rows, kept, bad_quote, bad_width = [], [], [], []
    for i, line in enumerate(lines):
        try:
            fields = next(csv.reader([line], delimiter=sep, strict=True))
        except (csv.Error, StopIteration):
            bad_quote.append(i - row_offset)
            continue
        if len(fields) > len(names):
            bad_width.append(i - row_offset)
            continue
        rows.append(fields + [""] * (len(names) - len(fields)))
        kept.append(i - row_offset)
    if problems is not None and bad_quote:
        problems.append(Problem.for_rows("unparseable_row", "line cannot be parsed (unterminated quote?): not used",
                                         bad_quote, file=file))
    if problems is not None and bad_width:
        problems.append(Problem.for_rows("unparseable_row", f"line has more fields than the {len(names)} header "
                                         "columns: not used", bad_width, file=file))
    df = pd.DataFrame(rows, columns=names, dtype=object).replace("", np.nan)
    df["_row"] = np.asarray(kept, dtype=np.int64)
    return df


def _decode_head(raw: bytes) -> tuple[str, str]:
    """The first bytes of a file as text, and the encoding to read the whole file with."""
    try:
        return raw.decode("utf-8-sig"), "utf-8-sig"
    except UnicodeDecodeError as exc:
        if exc.start >= len(raw) - 3:  # a character cut at the end of the sample
            return raw[:exc.start].decode("utf-8-sig"), "utf-8-sig"
        return raw.decode("latin-1"), "latin-1"


#: pandas before 3 reads floats not quite correctly rounded and cuts a cell at a NUL character
OLD_PANDAS = int(pd.__version__.split(".")[0]) < 3


def has_nul(path: Path) -> bool:
    """Whether the file holds a NUL byte (pandas < 3's C parser ends a cell there)."""
    import mmap

    with open(path, "rb") as fh:
        if fh.seek(0, 2) == 0:
            return False
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
            return m.find(b"\x00") >= 0


def number_parsing(path: Path) -> dict[str, Any]:
    """``pandas.read_csv`` options that read every cell as written: exact floats, NUL kept.

    pandas >= 3 needs none; before, the C parser needs ``float_precision="round_trip"``, and a
    file with NUL characters the python parser (which ends no cell at NUL and parses floats exactly).
    """
    if not OLD_PANDAS:
        return {}
    return {"engine": "python"} if has_nul(path) else {"float_precision": "round_trip"}


def _read_csv(path: Path, encoding: str, sep: str, decimal: str, skiprows: int, dtype, text_columns,
              file: str, problems: list[Problem]) -> pd.DataFrame:
    """The pandas reads of :func:`read_table` (fast C parser; line by line after a parse error)."""
    opts: dict[str, Any] = dict(sep=sep, skiprows=skiprows, encoding=encoding)
    try:
        raw_names = [str(c) for c in pd.read_csv(path, nrows=0, **opts).columns]
    except (pd.errors.ParserError, pd.errors.EmptyDataError):
        raw_names = []
    # cells are kept as written (no skipping of blanks after the delimiter); header names are stripped
    name = {c: c.strip() for c in raw_names}
    raw_of = {v: k for k, v in name.items()}
    text_columns = tuple(name.values()) if text_columns is None else text_columns
    na = {c: ([""] if name[c] in text_columns else NUMBER_NA) for c in raw_names} or [""]
    if isinstance(dtype, dict):
        dtype = {raw_of[k]: v for k, v in dtype.items() if k in raw_of}
    kw: dict[str, Any] = dict(decimal=decimal, keep_default_na=False, na_values=na, **opts, **number_parsing(path))
    try:
        try:
            df = pd.read_csv(path, dtype=dtype, **kw)
        except ValueError as exc:
            if isinstance(exc, (pd.errors.ParserError, UnicodeDecodeError)) or dtype is None:
                raise
            df = pd.read_csv(path, dtype={raw_of[c]: str for c in text_columns if c in raw_of}, **kw)
        df = df.rename(columns=lambda c: str(c).strip())
    except pd.errors.EmptyDataError:
        df = pd.DataFrame()
    except pd.errors.ParserError:
        text = path.read_bytes().decode(encoding)
        df = lines_table(text, sep, skiprows=skiprows, file=file, problems=problems)
        for c in df.columns:
            if c not in text_columns and c != "_row":
                df[c] = df[c].where(~df[c].isin(NUMBER_NA), np.nan)
    df.attrs["text_columns"] = text_columns
    return df


def read_table(path: str | Path, *, sep: str | None = None, decimal: str | None = None, skiprows: int = 0,
               dtype=None, text_columns: tuple[str, ...] | None = (), problems: list[Problem] | None = None,
               file: str | None = None) -> pd.DataFrame:
    """Read a delimited table; see the module docstring.

    Parameters
    ----------
    dtype : dict or type, optional
        As :func:`pandas.read_csv`; when the cells do not fit (e.g. text in a number column)
        the table is read again with only ``text_columns`` as text (the importer's coercion
        reports the bad cells).
    text_columns : tuple of str or None
        Columns kept exactly as written: only an empty cell is missing (``NA``, ``null``,
        ``None``, ``nan`` are values). Other columns read pandas' usual missing-value words
        (``NA``, ``nan``, ``null`` ...) as missing. ``None``: every column is text.
    problems : list of Problem, optional
        Receives the encoding and bad-line reports.

    Returns
    -------
    DataFrame
        With a ``_row`` column (0-based data-row numbers) when lines were left out.
    """
    path = Path(path)
    file = file or str(path)
    problems = problems if problems is not None else []
    with open(path, "rb") as fh:
        head, encoding = _decode_head(fh.read(65536))
    s, d = sniff("\n".join(head.splitlines()[skiprows:skiprows + 21]), path.suffix.lower())
    sep, decimal = sep or s, decimal or d
    for attempt in (encoding, "latin-1"):
        try:
            df = _read_csv(path, attempt, sep, decimal, skiprows, dtype, text_columns, file, problems)
        except UnicodeDecodeError:  # not UTF-8 after the first 64 KiB
            continue
        encoding = attempt
        break
    if encoding == "latin-1":
        problems.append(Problem("encoding", "file is not UTF-8: read as Latin-1", severity="info", file=file))
    text_columns = df.attrs.pop("text_columns")
    if decimal == ",":
        for c in df.columns:
            if c not in text_columns and c != "_row" and not pd.api.types.is_numeric_dtype(df[c]):
                df[c] = df[c].str.replace(",", ".", regex=False)
    df.attrs.update(sep=sep, decimal=decimal)
    return df
