"""``spermtrack convert FILE -o OUT``: any importer -> canonical table + sidecar."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import input_files, load_tracks, resolve_inputs
from ._output import atomic_path, check_output


@app.command()
def convert(
    file: Annotated[Path, typer.Argument(help="Input track file (any importable format; one file).")],
    output: Annotated[Path, typer.Option("-o", "--output",
                                         help="Canonical output: .csv or .parquet (+ OUT.meta.json sidecar).")],
    input_format: o.InputFormatOpt = o.InputFormat.auto,
    map: o.MapOpt = None,
    fps: o.FpsOpt = None,
    units: o.UnitsOpt = None,
    time_units: o.TimeUnitsOpt = None,
    pixel_size_um: o.PixelSizeOpt = None,
    head_axis_forward: o.HeadForwardOpt = False,
    condition: o.ConditionOpt = None,
    jump_threshold: o.JumpThresholdOpt = None,
    max_gap_frames: o.MaxGapOpt = None,
    smooth_hz: o.SmoothHzOpt = None,
    smooth_beats: o.SmoothBeatsOpt = None,
    trace_start_tolerance_um: o.TraceStartOpt = None,
    species: o.SpeciesOpt = None,
    beat_band: o.BeatBandOpt = None,
    band: o.BandAlias = None,
    beat_frequency: o.BeatFrequencyOpt = None,
    beat_hz: o.BeatHzAlias = None,
    jobs: o.JobsOpt = 0,
) -> None:
    """Import a track file into a canonical table and sidecar.

    FILE is written as the canonical track table OUT and OUT.meta.json.

    Rows the importer could not use and repairs it made are listed on stderr. The output is
    written atomically and never onto the input. Exit 0 when everything was imported, 1 when
    some rows were not used, 2 when FILE cannot be read or OUT cannot be written.
    """
    from ..io import write_tracks

    ro = o.read_options(locals())
    paths = resolve_inputs([file])
    if len(paths) != 1:
        raise fail(f"{file}: convert takes one track file, this names {len(paths)}")
    path = paths[0]
    check_output(output, input_files(path), (".csv", ".parquet", ".pq"))
    tracks = load_tracks(path, format=input_format.value,
                         **ro.read_kwargs)
    with atomic_path(output) as tmp:
        write_tracks(tracks, tmp)
    say(f"wrote {len(tracks)} tracks, {len(tracks.data)} rows ({tracks.meta.get('source_format')}) "
        f"to {output} (+ {output.name}.meta.json)")
    for p in tracks.problems:
        say(str(p))
    n_err = sum(p.severity == "error" for p in tracks.problems)
    raise typer.Exit(EXIT_PROBLEMS if n_err else EXIT_OK)
