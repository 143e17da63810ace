"""Import options shared by ``validate``, ``convert``, ``analyze`` and ``infer-asymmetry``
(typer parameters -> read_tracks kwargs), so any importable file can be analysed directly."""
from __future__ import annotations

from pathlib import Path

import typer

InputFormat = typer.Option("auto", "--input-format", "-i",
                           help="Importer: auto, canonical, generic, trackmate-csv, trackmate-xml, trackpy, mat, spermq-mf.")
Map = typer.Option(None, "--map", help="Column mapping canonical=source, e.g. track_id=Cell,frame=Slice,x=PosX,y=PosY.")
Fps = typer.Option(None, "--fps", help="Frames per second (time = frame / fps).")
Units = typer.Option(None, "--units", help="Length unit of the source positions: um, nm, mm, px (with --pixel-size-um).")
TimeUnits = typer.Option(None, "--time-units", help="Unit of the source time column: s, ms, frame.")
PixelSize = typer.Option(None, "--pixel-size-um", help="Micrometres per pixel when --units px.")
HeadForward = typer.Option(False, "--head-axis-forward",
                           help="The source's head axis points forward (towards the head tip): flip it.")
Scheduler = typer.Option(None, "--scheduler", help="Run on a Dask cluster: scheduler address (tcp://HOST:8786) "
                         "or 'local' (a temporary LocalCluster); default: local worker processes (--jobs).")
Jobs = typer.Option(0, "--jobs", "-j", min=0, help="Worker processes (0: all available cores).")
BeatHz = typer.Option(None, "--beat-frequency", help="Beat frequency, Hz (SpermQ-MF: the one-beat window for xi1).")


def import_options(map: str | None, fps: float | None, units: str | None, time_units: str | None,
                   pixel_size_um: float | None, head_axis_forward: bool, beat_frequency: float | None) -> dict:
    """Only the options the user gave (each importer takes its own subset)."""
    opts = {"map": map, "fps": fps, "units": units, "time_units": time_units, "pixel_size_um": pixel_size_um,
            "beat_frequency_hz": beat_frequency}
    opts = {k: v for k, v in opts.items() if v is not None}
    if head_axis_forward:
        opts["head_axis_forward"] = True
    return opts


def check_input(path: Path) -> None:
    from ._app import fail

    if not path.exists():
        raise fail(f"{path}: no such file")
    if path.is_dir():
        raise fail(f"{path}: is a directory, not a track file")
