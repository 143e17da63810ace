"""``spermtrack convert FILE -o OUT``: any importer -> canonical table + sidecar."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import input_files, load_tracks, resolve_inputs, stream_input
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
    from ..io import write_partitions, write_tracks

    cond = o.conditioning_settings(condition, jump_threshold, max_gap_frames, smooth_hz, smooth_beats,
                                   trace_start_tolerance_um)
    band_hz = o.parse_band(o.either(beat_band, band, "--beat-band", "--band"))
    preset = o.species_preset(species, band_hz)
    beat = o.either(beat_frequency, beat_hz, "--beat-frequency", "--beat-hz")
    paths = resolve_inputs([file])
    if len(paths) != 1:
        raise fail(f"{file}: convert takes one track file, this names {len(paths)}")
    path = paths[0]
    check_output(output, input_files(path), (".csv", ".parquet", ".pq"))
    read = dict(conditioning=cond, species=preset, beat_band=band_hz,
                **o.import_options(map, fps, units, time_units, pixel_size_um, head_axis_forward, beat))
    try:  # a large canonical file is converted partition by partition (memory of one partition)
        parts = stream_input(path, format=input_format.value, need_fps=False, **read)
    except ValueError as exc:
        raise fail(str(exc) if str(path) in str(exc) else f"{path}: {exc}")
    if parts is not None:
        with atomic_path(output) as tmp:
            n_tracks, n_rows, problems = write_partitions(parts, tmp)
        fmt = parts.meta.get("source_format", "canonical")
    else:
        tracks = load_tracks(path, format=input_format.value, **read)
        with atomic_path(output) as tmp:
            write_tracks(tracks, tmp)
        n_tracks, n_rows, problems, fmt = len(tracks), len(tracks.data), tracks.problems, tracks.meta.get("source_format")
    say(f"wrote {n_tracks} tracks, {n_rows} rows ({fmt}) to {output} (+ {output.name}.meta.json)")
    for p in problems:
        say(str(p))
    n_err = sum(p.severity == "error" for p in problems)
    raise typer.Exit(EXIT_PROBLEMS if n_err else EXIT_OK)
