"""``spermtrack validate FILE``: every schema and data problem with its track, rows and reason."""
from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from . import _io_options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, fail


class FailOn(str, Enum):
    error = "error"
    warning = "warning"


@app.command()
def validate(
    file: Path = typer.Argument(..., help="Track file to check (any importable format)."),
    input_format: str = o.InputFormat,
    map: str = o.Map,
    fps: float = o.Fps,
    units: str = o.Units,
    time_units: str = o.TimeUnits,
    pixel_size_um: float = o.PixelSize,
    head_axis_forward: bool = o.HeadForward,
    beat_frequency: float = o.BeatHz,
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Report on stdout: table, csv or json."),
    as_json: bool = typer.Option(False, "--json", help="Same as --format json."),
    output: Path = typer.Option(None, "-o", "--output", help="Write the report to .csv/.parquet/.json."),
    fail_on: FailOn = typer.Option(FailOn.warning, "--fail-on",
                                   help="Exit 1 on problems of this severity or worse (info notes never fail)."),
    chunksize: int = typer.Option(100_000, "--chunksize", help="Rows per chunk when streaming canonical files."),
) -> None:
    """Check a track file: schema (columns, types, groups, sidecar) and data (empty cells, time order,
    duplicates, gaps, single samples, quaternion norms, directors, units).

    One row per problem: severity, kind, file, track, rows (0-based data rows), column, message.
    Exit 0 clean, 1 problems, 2 unreadable file or bad arguments.
    """
    from ..io import validate as run_validate
    from ..problems import problems_frame

    o.check_input(file)
    opts = o.import_options(map, fps, units, time_units, pixel_size_um, head_axis_forward, beat_frequency)
    try:
        problems = run_validate(file, format=input_format, chunksize=chunksize, **opts)
    except (ValueError, KeyError, OSError, UnicodeDecodeError) as exc:
        raise fail(f"{exc}" if str(file) in str(exc) else f"{file}: {exc}")
    counts = {s: sum(p.severity == s for p in problems) for s in ("error", "warning", "info")}
    err_console.print(f"{file}: {counts['error']} errors, {counts['warning']} warnings, {counts['info']} notes",
                      highlight=False)
    fmt = OutputFormat.json if as_json else out_format
    if problems or fmt != OutputFormat.table or output is not None:
        frame = problems_frame(problems)
        if fmt == OutputFormat.table and output is None:
            frame = frame.astype(object).where(frame.notna(), "")
        emit(frame, fmt, output, title=f"problems in {file}")
    failing = counts["error"] + (counts["warning"] if fail_on == FailOn.warning else 0)
    raise typer.Exit(EXIT_PROBLEMS if failing else EXIT_OK)
