"""Outputs of every command: checked before any work, written atomically, units carried along.

* :func:`check_output` refuses (exit 2) an output that is an input (or one of its sidecars),
  a directory, in a directory that does not exist, or with an unknown suffix.
* :func:`atomic_path` writes through a temporary directory next to the target and renames
  every file into place only when writing succeeded: a failed run leaves nothing half written.
* :func:`emit` writes a result table: to ``-o`` (.csv, .parquet, .json + ``FILE.meta.json``
  with the units of the columns) or to stdout (a table that fits the terminal, csv or json).

Non-finite values: CSV leaves NaN empty and writes infinities as ``inf``/``-inf``; JSON writes
every non-finite number as ``null``; Parquet keeps them; the terminal shows NaN as blank.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any


from ._app import _console, fail, safe, say
from ._options import OutputFormat

if TYPE_CHECKING:  # loaded on first use: `spermtrack --help` must not pay for them
    import pandas as pd


TABLE_SUFFIXES = (".csv", ".parquet", ".pq", ".json")
#: Width used when stdout is not a terminal and COLUMNS is not set.
DEFAULT_WIDTH = 100
#: Width a wrapping prose column (a message) is given at least.
FLEX_WIDTH = 24


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_output(output: Path | None, inputs: Iterable[Path] = (), suffixes: tuple[str, ...] = TABLE_SUFFIXES,
                 what: str = "-o") -> None:
    """Exit 2 (one line) unless ``output`` can be written without touching an input.

    The parent directory must exist (it is never created: a typo should not make a tree).
    """
    if output is None:
        return
    if output.is_dir():
        raise fail(f"{what} {output}: is a directory; name a file in it")
    if suffixes and output.suffix.lower() not in suffixes:
        raise fail(f"{what} {output}: the suffix must be {', '.join(suffixes)}")
    parent = output.parent if str(output.parent) else Path(".")
    if not parent.is_dir():
        raise fail(f"{what} {output}: directory {parent} does not exist (create it first)")
    targets = [output, output.with_name(output.name + ".meta.json"),
               output.with_name(output.name + ".centreline.parquet")]
    for src in inputs:
        for t in targets:
            if _same(t, src) or t.absolute() == src.absolute():
                raise fail(f"{what} {output}: would overwrite the input {src}; choose another file")


@contextlib.contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """A path to write ``target`` (and its sidecars) to; moved into place on success.

    Every file the block writes into the temporary directory is renamed next to ``target``
    (same file system, so each rename is atomic); on an exception nothing is moved.
    """
    parent = target.parent if str(target.parent) else Path(".")
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent))
    try:
        yield tmp / target.name
        for f in sorted(tmp.iterdir()):
            os.replace(f, parent / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _clean(v: Any) -> Any:
    import pandas as pd
    if hasattr(v, "item") and not isinstance(v, (list, dict, str)):
        try:
            v = v.item()
        except (ValueError, AttributeError):
            return v
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if v is pd.NA or v is pd.NaT:
        return None
    return v


def records(df: pd.DataFrame) -> list[dict]:
    """DataFrame -> list of JSON-safe dicts (every non-finite number -> null)."""
    return [{str(k): _clean(v) for k, v in row.items()} for row in df.to_dict(orient="records")]


def units_meta(df: pd.DataFrame, command: str | None = None) -> dict:
    """The sidecar of a result file: units per column and the conventions used."""
    units = {str(k): v for k, v in (df.attrs.get("units") or {}).items() if k in df.columns}
    return {"kind": "spermtrack result table", "command": command, "columns": [str(c) for c in df.columns],
            "units": units,
            "non_finite": "csv: NaN empty, infinities inf/-inf; json: null; parquet: kept",
            "status_codes": "status_code columns: see spermtrack.status.CODES"}


def _write_table(df: pd.DataFrame, path: Path) -> None:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        df.to_csv(path, index=False)
    elif suffix in (".parquet", ".pq"):
        df.to_parquet(path, index=False)
    else:
        path.write_text(json.dumps(records(df), indent=1, allow_nan=False), encoding="utf-8")


def write_table(df: pd.DataFrame, output: Path, command: str | None = None) -> None:
    """``df`` to ``output`` + ``output.meta.json``, atomically."""
    with atomic_path(output) as tmp:
        _write_table(df, tmp)
        side = tmp.with_name(tmp.name + ".meta.json")
        side.write_text(json.dumps(units_meta(df, command), indent=1, allow_nan=False), encoding="utf-8")
    say(f"wrote {len(df)} rows to {output} (+ {output.name}.meta.json: units)")


def _cell(v: Any, digits: int) -> str:
    import pandas as pd
    if v is None or v is pd.NA:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:.{digits}g}"
    return safe(v)


def terminal_width() -> int:
    """COLUMNS if set, else the terminal's width, else :data:`DEFAULT_WIDTH`."""
    return shutil.get_terminal_size(fallback=(DEFAULT_WIDTH, 24)).columns


def fit_columns(cells: pd.DataFrame, width: int, keep: int = 1, flex: tuple[str, ...] = ()) -> tuple[list[str], list[str]]:
    """Columns (in order) whose natural widths fit ``width``, and the ones left out.

    The first ``keep`` columns are always shown; ``flex`` columns (prose) count as at most
    :data:`FLEX_WIDTH` characters: they wrap. Rich's box needs 3 characters per column + 1.
    """
    shown: list[str] = []
    dropped: list[str] = []
    used = 1
    for i, c in enumerate(cells.columns):
        w = max([len(str(c))] + [len(s) for s in cells[c]])
        w = (min(w, FLEX_WIDTH) if c in flex else w) + 3
        if i < keep or used + w <= width:
            shown.append(c)
            used += w
        else:
            dropped.append(c)
    return shown, dropped


def display_sources(paths) -> list[str]:
    """Short names of input files for a terminal table: the file names when they tell the files
    apart, else the paths below their common folder (csv/json/-o keep the paths as given)."""
    import os

    text = ["" if p is None else str(p) for p in paths]
    distinct = sorted(set(text))
    if len({os.path.basename(t) for t in distinct}) == len(distinct):
        return [os.path.basename(t) for t in text]
    try:
        root = os.path.commonpath([os.path.dirname(t) or "." for t in distinct])
    except ValueError:  # mixed absolute and relative paths
        return text
    return [os.path.relpath(t, root) if t else t for t in text]


def print_table(df: pd.DataFrame, title: str | None = None, wide: bool = False, digits: int = 4,
                flex: tuple[str, ...] = ()) -> None:
    """A terminal table on stdout: no cell wraps (but the prose ``flex`` columns); columns that do
    not fit are named on stderr."""
    import pandas as pd
    from rich.table import Table

    cells = pd.DataFrame({c: [_cell(v, digits) for v in df[c]] for c in df.columns}, columns=df.columns)
    if "source" in cells.columns:  # a batch: long folder paths would crowd out the results
        cells["source"] = display_sources(df["source"])
    width = terminal_width()
    dropped: list[str] = []
    if wide:
        shown = [str(c) for c in cells.columns]
    else:
        shown, dropped = fit_columns(cells, width, flex=flex)
    table = Table(title=safe(title) if title else None, show_lines=False)
    for c in shown:
        if c in flex and not wide:
            table.add_column(safe(c), overflow="fold", min_width=min(FLEX_WIDTH, len(str(c))))
        else:
            table.add_column(safe(c), no_wrap=True, overflow="ignore")
    for row in cells[shown].itertuples(index=False):
        table.add_row(*row)
    natural = _console(width=100_000).measure(table).maximum
    screen = _console(width=max(width, natural) if wide else width, soft_wrap=False)
    screen.print(table, crop=False)
    if dropped:
        say(f"note: {len(dropped)} column(s) not shown at width {width} (--wide or --format csv|json show them): "
            f"{', '.join(dropped)}")


def emit(df: pd.DataFrame, fmt: OutputFormat = OutputFormat.table, output: Path | None = None,
         title: str | None = None, float_digits: int = 4, wide: bool = False, command: str | None = None,
         flex: tuple[str, ...] = ()) -> None:
    """Write a result table per the output contract (``output`` by suffix, else ``fmt`` on stdout)."""
    if output is not None:
        if output.suffix.lower() not in TABLE_SUFFIXES:
            raise fail(f"{output}: output suffix must be .csv, .parquet or .json")
        write_table(df, output, command)
        return
    if fmt == OutputFormat.csv:
        df.to_csv(sys.stdout, index=False)
    elif fmt == OutputFormat.json:
        sys.stdout.write(json.dumps(records(df), indent=1, allow_nan=False) + "\n")
    else:
        print_table(df, title=title, wide=wide, digits=float_digits, flex=flex)
