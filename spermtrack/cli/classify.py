"""``spermtrack classify FILES``: path mode + confidence + features per track."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import count_tracks, each_input, guarded, partitions_note, start, streamed, with_source
from ._output import emit
from ._progress import StageProgress

SHOWN = ["source", "track_id", "mode", "mode_confidence", "mode_status_code", "mode_rule", "path_n_beats",
         "path_roll_deg_per_beat", "path_avg_radius_ratio", "path_loop_rate", "path_centre_pass_fraction"]


@app.command()
def classify(
    files: o.Files,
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
    min_confidence: Annotated[float | None, typer.Option(
        "--min-confidence", parser=o.Number(ge=0, le=1),
        help="Abstain ('unclassified') below this class probability, in [0, 1] (default 0.6).")] = None,
    all_features: Annotated[bool, typer.Option("--features/--no-features",
                                               help="Table output: every feature column (same as --wide).")] = False,
    training_table: Annotated[Path | None, typer.Option(
        "--training-table", help="Fit the classifier on this feature table instead of the bundled one.")] = None,
    jobs: o.JobsOpt = 0,
    scheduler: o.SchedulerOpt = None,
    workers: o.WorkersAlias = None,
    out_format: o.FormatOpt = o.OutputFormat.table,
    output: o.OutputOpt = None,
    wide: o.WideOpt = False,
) -> None:
    """Path mode per track, with its confidence and features.

    Modes: SR CR HR TR SS HL or unclassified.

    Class probabilities and the path features the mode rests on. Exit 0 when every track was
    classified, 1 when some could not be (each still reported) or a file could not be read,
    2 on unusable options or no readable input.
    """
    from ..classify import classify as run
    from ..classify.model import default_classifier
    from ..parallel import map_track_partitions
    from ..status import add_status_codes

    ro = o.read_options(locals())
    beat = ro.beat_frequency
    jobs = o.either(jobs, workers, "--jobs", "--workers")
    inputs, read = start(files, input_format, output,
                         **ro.read_kwargs)
    if training_table is not None and not training_table.is_file():
        raise fail(f"--training-table {training_table}: no such file")
    try:
        clf = default_classifier(training_table)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        raise fail(f"--training-table: {exc}")
    frames, n_unclassified, input_errors = [], 0, 0
    with StageProgress(len(inputs.files)) as bar:
        for path, tracks in each_input(inputs, stream=True, **read):
            with guarded(inputs, path):
                bar.start_file(path.name, count_tracks(tracks), "path modes")
                kw = dict(classifier=clf, beat_frequency=beat, min_confidence=min_confidence)
                if streamed(tracks):  # a large file, read partition by partition
                    table, problems = map_track_partitions(run, tracks, n_jobs=jobs, scheduler=scheduler,
                                                           progress=bar.progress, **kw)
                else:
                    table, problems = run(tracks, n_jobs=jobs, scheduler=scheduler, **kw), tracks.problems
                table = add_status_codes(table)
                n_bad = int((table["mode"] == "unclassified").sum())
                n_unclassified += n_bad
                input_errors += sum(p.severity == "error" for p in problems)
                say(f"{path}: {len(table)} tracks, {len(table) - n_bad} classified, {n_bad} unclassified"
                    + partitions_note(tracks))
                for tid, status in zip(table["track_id"], table["mode_status"]):
                    if status != "ok":  # reasons and notes
                        say(f"  track {tid}: {status}")
                guessed = table[table["path_beat_frequency_source"] == "estimated"]
                if len(guessed):
                    time_unit = tracks.meta.get("units", {}).get("time", "s")
                    say(f"  note: beat frequency estimated from the track for {len(guessed)} track(s) "
                        f"(e.g. {guessed['track_id'].iloc[0]}: {guessed['path_beat_frequency_hz'].iloc[0]:.3g} per "
                        f"{time_unit}); give beat_frequency_hz in the sidecar or --beat-frequency")
                frames.append((path, table))
    if inputs.exit_code == 2:
        raise typer.Exit(2)
    table = with_source(frames)
    wide = wide or all_features
    if output is None and out_format == o.OutputFormat.table and not wide:
        shown = [c for c in SHOWN if c in table.columns and (c != "source" or inputs.batch)]
        emit(table[shown], out_format, None, title="path modes" if inputs.batch else f"path modes in {files[0]}")
    else:
        emit(table, out_format, output, title="path modes", wide=wide, command="classify")
    raise typer.Exit(EXIT_PROBLEMS if n_unclassified or input_errors or inputs.failed else EXIT_OK)
