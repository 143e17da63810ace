"""``spermtrack analyze FILE``: every per-track observable, one row per track."""
from __future__ import annotations

from pathlib import Path

import typer

from . import _io_options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, fail, load_tracks


#: Columns shown by the terminal table (the rest are in csv/json/-o output).
TABLE_COLUMNS = ["track_id", "status", "mode", "mode_confidence", "psi1_deg", "psi2_deg", "psi3_deg",
                 "dT_rot_beats", "progressive_speed", "helix_radius", "pitch", "VCL_3d", "VCL_2d", "grade_3d",
                 "grade_2d", "mode_status", "casa_status"]


@app.command()
def analyze(
    file: Path = typer.Argument(..., help="Track file (canonical CSV/Parquet + sidecar, or any importer)."),
    format: str = o.InputFormat,
    map: str = o.Map,
    fps: float = o.Fps,
    units: str = o.Units,
    time_units: str = o.TimeUnits,
    pixel_size_um: float = o.PixelSize,
    head_axis_forward: bool = o.HeadForward,
    beat_frequency: float = typer.Option(None, "--beat-frequency", min=0.0,
                                         help="Beat frequency [Hz] for all tracks (default: sidecar, else "
                                              "estimated per track)."),
    n_boot: int = typer.Option(200, "--n-boot", min=0, help="Bootstrap replicates (0: no uncertainties)."),
    ci: float = typer.Option(0.9, "--ci", min=0.5, max=0.999, help="Coverage of the _lo/_hi intervals."),
    seed: int = typer.Option(0, "--seed", help="Bootstrap seed."),
    jobs: int = typer.Option(0, "--jobs", "-j", min=0, help="Worker processes (0: all available cores)."),
    scheduler: str = o.Scheduler,
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Output: table, csv or json."),
    output: Path = typer.Option(None, "-o", "--output", help="Write results to .csv/.parquet/.json."),
) -> None:
    """Precession axis, tilt angles psi, periods, central axis and helix of every track, with
    bootstrap uncertainties, the path mode and 3D/2D CASA, and a status per part per track. Exit 0 all ok, 1 some tracks (or rows) had
    problems (every track is still reported), 2 unreadable input."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from ..analysis import analyze as run_analyze

    if output is not None and output.suffix.lower() not in (".csv", ".parquet", ".pq", ".json"):
        raise fail(f"{output}: output suffix must be .csv, .parquet or .json")
    tracks = load_tracks(file, format=format, **o.import_options(map, fps, units, time_units, pixel_size_um,
                                                                  head_axis_forward, beat_frequency))
    import_errors = [p for p in tracks.problems if p.severity == "error"]
    for p in import_errors[:20]:
        err_console.print(str(p), highlight=False)
    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err_console, transient=True) as bar:
        task = bar.add_task("observables", total=len(tracks))
        table = run_analyze(tracks, beat_frequency=beat_frequency, n_boot=n_boot, ci=ci, seed=seed, n_jobs=jobs,
                            scheduler=scheduler, progress=lambda done, total: bar.update(task, completed=done),
                            stage=lambda name: bar.update(task, description=name, completed=0))
    n_bad = int((table["status"] != "ok").sum())
    err_console.print(f"{file}: {len(table)} tracks, {len(table) - n_bad} ok, {n_bad} with a status "
                      f"(see the status column), {len(import_errors)} import errors")
    if output is None and out_format == OutputFormat.table:
        # the full table has ~120 columns: the terminal gets the headline ones, csv/json/-o get all
        shown = [c for c in TABLE_COLUMNS if c in table.columns]
        emit(table[shown], out_format, None,
             title=f"{file}: headline columns (--format csv|json or -o FILE give all {table.shape[1]})")
    else:
        emit(table, out_format, output, title=f"observables of {file}")
    raise typer.Exit(EXIT_PROBLEMS if (n_bad or import_errors) else EXIT_OK)
