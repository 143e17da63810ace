"""``spermtrack convert FILES -o OUT``: any importer -> canonical table + sidecar, one per input.

One input: ``-o OUT.csv|.parquet`` (or ``-o DIR``). Several inputs (files, a directory, a glob):
``-o DIR``, one canonical table per input named by its source (``DIR/<name>.csv``, ``--to
parquet``), because a canonical table has one sidecar (fps, units, beat frequency) and one
centreline: recordings of different cameras or settings stay apart, and ``analyze DIR`` reads
them back as a batch with a ``source`` column. A large canonical file (``STREAM_MIN_BYTES``) is
converted partition by partition (:func:`spermtrack.io.iter_tracks`): the memory of one partition.
"""
from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, EXIT_USAGE, app, fail, say
from ._inputs import Inputs, count_tracks, each_input, partitions_note, resolve_inputs, source_names, streamed
from ._output import atomic_path, check_output
from ._progress import StageProgress


class TableSuffix(str, Enum):
    csv = "csv"
    parquet = "parquet"


@app.command()
def convert(
    files: o.Files,
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="Canonical output: .csv or .parquet (+ OUT.meta.json sidecar) for one input; an "
        "existing directory: one table per input, DIR/<source>.csv (--to).")],
    to: Annotated[TableSuffix, typer.Option("--to", help="Table format of the files written into -o DIR.")
                  ] = TableSuffix.csv,
    input_format: o.InputFormatOpt = o.InputFormat.auto,
    map: o.MapOpt = None,
    fps: o.FpsOpt = None,
    units: o.UnitsOpt = None,
    time_units: o.TimeUnitsOpt = None,
    pixel_size_um: o.PixelSizeOpt = None,
    head_axis_forward: o.HeadForwardOpt = False,
    axis_fit: o.AxisFitOpt = None,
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
    """Import track files into canonical tables and sidecars.

    One input: written as the canonical track table OUT and OUT.meta.json. Several inputs (or
    -o an existing directory): one table per input, DIR/<source>.csv (or .parquet with --to
    parquet), <source> the file's stem (a SpermQ-MF set's common prefix), led by its folder
    where two stems are alike.

    Rows the importer could not use and repairs it made are listed on stderr. Every output is
    written atomically and never onto an input. An unreadable input among several is reported
    and skipped. Exit 0 when everything was imported, 1 when some rows were not used or some
    input could not be read, 2 when no input can be read or OUT cannot be written.
    """
    from ..io import write_partitions, write_tracks

    ro = o.read_options(locals())
    inputs = Inputs(resolve_inputs(files))
    if output.is_dir():
        targets = [output / f"{name}.{to.value}" for name in source_names(inputs.files)]
    elif inputs.batch:
        raise fail(f"-o {output}: {len(inputs.files)} inputs are converted one table each: give -o an existing "
                   "directory (a canonical table holds one recording: one sidecar, one fps and units)")
    else:
        targets = [output]
    for target in targets:
        check_output(target, inputs.all_inputs(), (".csv", ".parquet", ".pq"))
    target_of = dict(zip(inputs.files, targets))
    n_err = 0
    with StageProgress(len(inputs.files)) as bar:
        # a large canonical file is converted partition by partition (the memory of one partition)
        for path, tracks in each_input(inputs, format=input_format.value, stream=True, need_fps=False,
                                       **ro.read_kwargs):
            bar.start_file(path.name, count_tracks(tracks), "convert")
            target = target_of[path]
            try:
                with atomic_path(target) as tmp:
                    if streamed(tracks):  # a large file, partition by partition
                        n_tracks, n_rows, problems = write_partitions(tracks, tmp)
                    else:
                        write_tracks(tracks, tmp)
                        n_tracks, n_rows, problems = len(tracks), len(tracks.data), tracks.problems
            except (OSError, ValueError) as exc:
                inputs.skip(path, f"{target}: cannot write ({exc})")
                continue
            say(f"{path}: wrote {n_tracks} tracks, {n_rows} rows ({tracks.meta.get('source_format', 'canonical')})"
                f"{partitions_note(tracks)} to {target} (+ {target.name}.meta.json)")
            for p in problems:
                say(str(p))
            n_err += sum(p.severity == "error" for p in problems)
    if inputs.failed:
        say(f"{len(inputs.failed)} of {len(inputs.files)} inputs not converted: {', '.join(str(p) for p in inputs.failed)}")
    if inputs.exit_code == EXIT_USAGE:
        raise typer.Exit(EXIT_USAGE)
    raise typer.Exit(EXIT_PROBLEMS if n_err or inputs.failed else EXIT_OK)
