"""Deprecated: the option vocabulary lives in :mod:`spermtrack.cli._options`.

Kept so command modules written against the old layout keep importing; new code uses the
``Annotated`` aliases of ``_options`` (which also validate numbers).
"""
from __future__ import annotations

from pathlib import Path

import typer

from ._options import POSITIVE
from ._options import import_options as import_options

InputFormat = typer.Option("auto", "--input-format", "-i",
                           help="Importer: auto, canonical, generic, trackmate-csv, trackmate-xml, trackpy, mat, spermq-mf.")
Map = typer.Option(None, "--map", help="Column mapping canonical=source, e.g. track_id=Cell,frame=Slice,x=PosX,y=PosY.")
Fps = typer.Option(None, "--fps", parser=POSITIVE, help="Frames per second [1/s] (time = frame / fps).")
Units = typer.Option(None, "--units", help="Length unit of the source positions: um, nm, mm, px (with --pixel-size-um).")
TimeUnits = typer.Option(None, "--time-units", help="Unit of the source time column: s, ms, frame.")
PixelSize = typer.Option(None, "--pixel-size-um", parser=POSITIVE, help="Micrometres per pixel [um] when --units px.")
HeadForward = typer.Option(False, "--head-axis-forward",
                           help="The source's head axis points forward (towards the head tip): flip it.")
BeatHz = typer.Option(None, "--beat-frequency", parser=POSITIVE, help="Beat frequency [Hz].")


def check_input(path: Path) -> None:
    from ._app import fail

    if not path.exists():
        raise fail(f"{path}: no such file")
    if path.is_dir():
        raise fail(f"{path}: is a directory, not a track file")
