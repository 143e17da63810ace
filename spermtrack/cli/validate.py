"""``spermtrack validate FILE``."""
from __future__ import annotations

from pathlib import Path

import typer

from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, load_tracks


@app.command()
def validate(
    file: Path = typer.Argument(..., help="Track file to check."),
    format: str = typer.Option("auto", "--input-format", help="Importer (auto by suffix/content)."),
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Output: table, csv or json."),
    output: Path = typer.Option(None, "-o", "--output", help="Write the report to .csv/.parquet/.json."),
) -> None:
    """Schema and data check: every problem with its track, rows and reason. Exit 0 clean, 1 problems, 2 unreadable."""
    from ..io import validate as run_validate
    from ..problems import problems_frame

    tracks = load_tracks(file, format=format)
    problems = run_validate(tracks)
    n_err = sum(p.severity == "error" for p in problems)
    err_console.print(f"{file}: {len(tracks)} tracks, {len(tracks.data)} rows, {n_err} errors, "
                      f"{len(problems) - n_err} warnings/notes")
    if problems:
        emit(problems_frame(problems), out_format, output, title=f"problems in {file}")
    raise typer.Exit(EXIT_PROBLEMS if n_err else EXIT_OK)
