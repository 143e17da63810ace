"""``spermtrack convert FILE -o OUT``: any importer -> canonical table + sidecar."""
from __future__ import annotations

from pathlib import Path

import typer

from . import _io_options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, err_console, fail


@app.command()
def convert(
    file: Path = typer.Argument(..., help="Input track file (any importable format)."),
    output: Path = typer.Option(..., "-o", "--output", help="Canonical output: .csv or .parquet (+ .meta.json sidecar)."),
    input_format: str = o.InputFormat,
    map: str = o.Map,
    fps: float = o.Fps,
    units: str = o.Units,
    time_units: str = o.TimeUnits,
    pixel_size_um: float = o.PixelSize,
    head_axis_forward: bool = o.HeadForward,
    beat_frequency: float = o.BeatHz,
) -> None:
    """Import FILE and write the canonical track table OUT and OUT.meta.json.

    Rows the importer could not use and repairs it made are listed on stderr. Exit 0 when
    everything was imported, 1 when some rows were not used, 2 when FILE cannot be read.
    """
    from ..io import read_tracks, write_tracks

    o.check_input(file)
    if output.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise fail(f"{output}: output must be .csv or .parquet")
    opts = o.import_options(map, fps, units, time_units, pixel_size_um, head_axis_forward, beat_frequency)
    try:
        tracks = read_tracks(file, format=input_format, **opts)
    except (ValueError, KeyError, OSError, UnicodeDecodeError) as exc:
        raise fail(f"{exc}" if str(file) in str(exc) else f"{file}: {exc}")
    write_tracks(tracks, output)
    err_console.print(f"wrote {len(tracks)} tracks, {len(tracks.data)} rows ({tracks.meta.get('source_format')}) "
                      f"to {output} (+ {output.name}.meta.json)", highlight=False)
    for p in tracks.problems:
        err_console.print(str(p), markup=False, highlight=False, soft_wrap=True)
    n_err = sum(p.severity == "error" for p in tracks.problems)
    raise typer.Exit(EXIT_PROBLEMS if n_err else EXIT_OK)
