"""``spermtrack analyze FILES``: every per-track observable, one row per track (or per window)."""
from __future__ import annotations

from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import each_input, guarded, partitions_note, start, streamed, with_source
from ._output import emit
from ._progress import StageProgress

#: Columns shown by the terminal table, most important first (csv/json/-o give all).
TABLE_COLUMNS = ["source", "track_id", "window", "t_start", "status_code", "mode", "psi1_deg", "psi2_deg", "psi3_deg",
                 "VCL_3d", "VSL_3d", "grade_3d", "grade_2d", "progressive_speed", "dT_rot_beats", "helix_radius",
                 "pitch", "mode_confidence", "VCL_2d", "mode_status_code", "casa_status_code", "status"]


@app.command()
def analyze(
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
    n_boot: Annotated[int, typer.Option("--n-boot", parser=o.NON_NEGATIVE_INT,
                                        help="Bootstrap replicates (0: no uncertainties).")] = 200,
    ci: Annotated[float, typer.Option("--ci", parser=o.FRACTION,
                                      help="Coverage of the _lo/_hi intervals, in (0, 1).")] = 0.9,
    seed: Annotated[int, typer.Option("--seed", help="Bootstrap seed.")] = 0,
    per_beat: Annotated[bool, typer.Option("--per-beat", help="One row per track per beat (same as "
                                           "--window-beats 1).")] = False,
    window_beats: Annotated[float | None, typer.Option(
        "--window-beats", parser=o.POSITIVE,
        help="One row per track per window of N beats (window, t_start, t_end [s] columns).")] = None,
    jobs: o.JobsOpt = 0,
    scheduler: o.SchedulerOpt = None,
    workers: o.WorkersAlias = None,
    out_format: o.FormatOpt = o.OutputFormat.table,
    output: o.OutputOpt = None,
    wide: o.WideOpt = False,
) -> None:
    """Every per-track observable: psi, helix, path mode, CASA.

    Precession axis, tilt angles psi [deg], rotation and translation periods, central axis and
    helix of every track with bootstrap intervals, the path mode and 3D/2D CASA; each part has
    its own status and status_code. Exit 0 all ok, 1 some tracks, rows or files had problems
    (every readable track is still reported), 2 unusable arguments or no readable input.
    """
    from ..analysis import analyze as run_analyze
    from ..analysis import analyze_partitions
    from ..parallel import parallel_worth_it, partitions_in_workers
    from ..status import add_status_codes
    from ..windows import analyze_windows

    ro = o.read_options(locals())
    preset, beat = ro.species, ro.beat_frequency
    jobs = o.either(jobs, workers, "--jobs", "--workers")
    if per_beat and window_beats is not None and window_beats != 1:
        raise fail(f"--per-beat is --window-beats 1; got --window-beats {window_beats:g} too")
    n_win = 1.0 if per_beat else window_beats
    inputs, read = start(files, input_format, output,
                         **ro.read_kwargs)
    frames, n_import_errors = [], 0
    with StageProgress(len(inputs.files)) as bar:
        for path, tracks in each_input(inputs, stream=not n_win, **read):
            with guarded(inputs, path):
                kw = dict(beat_frequency=beat, n_boot=n_boot, ci=ci, seed=seed, n_jobs=jobs, progress=bar.progress,
                          stage=bar.stage, species=preset, scheduler=scheduler)
                if streamed(tracks):  # a large file, read partition by partition
                    bar.start_file(path.name, tracks.n_tracks,
                                   _first_stage(partitions_in_workers(tracks, jobs, scheduler)))
                    table, problems = analyze_partitions(tracks, **kw)
                    errors = _import_errors(problems, path)
                else:
                    errors = _import_errors(tracks.problems, path)
                    in_workers = not n_win and parallel_worth_it(tracks, jobs, scheduler)
                    bar.start_file(path.name, len(tracks), _first_stage(in_workers))
                    table = analyze_windows(tracks, n_win, **kw) if n_win else run_analyze(tracks, **kw)
                n_import_errors += len(errors)
                table = add_status_codes(table)
                n_bad = int((table["status"].fillna("") != "ok").sum()) if "status" in table else 0
                unit = "windows" if n_win else "tracks"
                say(f"{path}: {len(table)} {unit}, {len(table) - n_bad} ok, {n_bad} with a status (see status_code), "
                    f"{len(errors)} import errors" + partitions_note(tracks))
                frames.append((path, table))
    table = with_source(frames)
    if inputs.failed:
        say(f"{len(inputs.failed)} of {len(inputs.files)} files could not be read: {', '.join(map_str(inputs.failed))}")
    if inputs.exit_code == 2:
        raise typer.Exit(2)
    if output is None and out_format == o.OutputFormat.table:
        shown = [c for c in TABLE_COLUMNS if c in table.columns and (c != "source" or inputs.batch)]
        emit(table if wide else table[shown], out_format, None, wide=wide,
             title=f"{'analysis' if inputs.batch else files[0]}: headline columns (--format csv|json or -o FILE "
                   f"give all {table.shape[1]})")
    else:
        emit(table, out_format, output, command="analyze")
    bad = "status" in table and bool((table["status"].fillna("") != "ok").any())
    raise typer.Exit(EXIT_PROBLEMS if (bad or n_import_errors or inputs.failed) else EXIT_OK)


def _first_stage(in_workers: bool) -> str:
    """The progress label while the analysis starts: in one process the stages follow one another
    (observables, CASA, path modes, each named when it starts); workers do all three per group."""
    return "observables, CASA and path modes (workers)" if in_workers else "observables"


def _import_errors(problems: list, path) -> list:
    """The import errors among ``problems``, the first 20 said on stderr."""
    errors = [p for p in problems if p.severity == "error"]
    for p in errors[:20]:
        say(str(p))
    if len(errors) > 20:
        say(f"... and {len(errors) - 20} more import errors in {path} (spermtrack validate lists them)")
    return errors


def map_str(failed: dict) -> list[str]:
    return [str(p) for p in failed]
