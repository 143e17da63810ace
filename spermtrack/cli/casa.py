"""``spermtrack casa FILE``: 3D and 2D CASA, their deviations and class agreement."""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Literal, cast

import typer

from . import _io_options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, fail, load_tracks


def parse_view_axis(text: str):
    """``"x"``, ``"y"``, ``"z"`` or three comma-separated numbers (``"0,1,1"``)."""
    text = text.strip()
    if text.lower() in ("x", "y", "z"):
        return text.lower()
    try:
        vec = [float(v) for v in text.split(",")]
    except ValueError:
        vec = []
    if len(vec) != 3:
        raise fail(f"--view-axis must be x, y, z or three comma-separated numbers, got {text!r}")
    return vec


def long_table(table):
    """Per-track CASA table -> one row per track and parameter (terminal view)."""
    import pandas as pd

    from ..casa import PARAMETERS

    units = table.attrs.get("units", {})
    rows = [{"track_id": r["track_id"], "parameter": p, "unit": units.get(f"{p}_3d", ""),
             "3D": r[f"{p}_3d"], "2D": r[f"{p}_2d"], "deviation": r[f"{p}_dev"]}
            for r in table.to_dict(orient="records") for p in PARAMETERS]
    return pd.DataFrame(rows, columns=["track_id", "parameter", "unit", "3D", "2D", "deviation"])


@app.command()
def casa(
    file: Path = typer.Argument(..., help="Track file (canonical CSV/Parquet + sidecar)."),
    fps: float = typer.Option(None, "--fps", help="Sampling rate, frames per second (per beat for "
                              "dimensionless tracks). Default: the sidecar's fps."),
    window_s: float = typer.Option(None, "--window-s", help="Averaging window in seconds (beats). "
                                   "Default: one beat period if known, else 1/6 s; opencasa: 4 frames."),
    view_axis: str = typer.Option("z", "--view-axis", help="Viewing direction of the 2D projection: "
                                  "x, y, z or 'nx,ny,nz'."),
    mode: str = typer.Option("default", "--mode", help="default or opencasa (openCASA's definitions)."),
    progressive: str = typer.Option("VAP", "--progressive-velocity",
                                    help="Velocity that grades progressive motility: VAP or VSL."),
    format: str = typer.Option("auto", "--input-format", help="Importer (auto by suffix/content)."),
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Output: table, csv or json."),
    output: Path = typer.Option(None, "-o", "--output", help="Write results to .csv/.parquet/.json."),
    jobs: int = o.Jobs,
    scheduler: str = o.Scheduler,
) -> None:
    """VCL VSL VAP LIN STR WOB ALH BCF in 3D and on a 2D projection, (2D-3D)/3D deviations, WHO grade
    and hyperactivation from each and where they disagree. Exit 0 ok, 1 some tracks had problems,
    2 unusable arguments or file."""
    from ..casa import casa as run_casa
    from ..casa.driver import CLASS_COLUMNS

    if mode not in ("default", "opencasa"):
        raise fail(f"--mode must be default or opencasa, got {mode!r}")
    axis = parse_view_axis(view_axis)
    tracks = load_tracks(file, format=format)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            table = run_casa(tracks, fps=fps, window_s=window_s, view_axis=axis, mode=cast(Literal["default", "opencasa"], mode),
                             thresholds={"progressive_velocity": progressive.upper()}, n_jobs=jobs,
                             scheduler=scheduler)
    except ValueError as exc:
        raise fail(f"{file}: {exc}")
    for w in caught:
        err_console.print(f"[yellow]note:[/] {w.message}", highlight=False)
    bad = table[table["casa_status"] != "ok"]
    err_console.print(f"{file}: {len(table)} tracks, fps {table.attrs['fps_source']} "
                      f"({table['fps'].iloc[0] if len(table) else float('nan'):g}), mode {mode}, "
                      f"view along {view_axis}; {len(bad)} with problems", highlight=False)
    for row in bad.itertuples(index=False):
        err_console.print(f"  track {row.track_id}: {row.casa_status}", highlight=False)
    if output is None and out_format == OutputFormat.table:
        # 40 columns do not fit a terminal: one row per track and parameter, then the classes
        emit(long_table(table), out_format, None, title=f"CASA of {file} (deviation = (2D-3D)/3D)")
        emit(table[["track_id", "casa_status", "fps", "window_s"] + CLASS_COLUMNS], out_format, None,
             title="motility classes, 3D vs 2D")
    else:
        emit(table, out_format, output, title=f"CASA of {file}")
    raise typer.Exit(EXIT_PROBLEMS if len(bad) else EXIT_OK)
