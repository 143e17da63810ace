"""``spermtrack validate FILES``: every schema and data problem with its track, rows and reason."""
from __future__ import annotations

from enum import Enum
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, say
from ._inputs import _format_of, read_input, start
from ._output import emit


class FailOn(str, Enum):
    error = "error"
    warning = "warning"


@app.command()
def validate(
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
    jobs: o.JobsOpt = 0,
    out_format: o.FormatOpt = o.OutputFormat.table,
    as_json: Annotated[bool, typer.Option("--json", hidden=True, help="Deprecated: --format json.")] = False,
    output: o.OutputOpt = None,
    wide: o.WideOpt = False,
    fail_on: Annotated[FailOn, typer.Option(
        "--fail-on", help="Exit 1 on problems of this severity or worse (info notes never fail).")] = FailOn.warning,
    chunksize: Annotated[int, typer.Option("--chunksize", parser=o.COUNT,
                                           help="Rows per chunk when streaming canonical files.")] = 100_000,
) -> None:
    """Check track files: schema, sidecar and data problems.

    Schema (columns, types, groups, sidecar) and data (empty cells, time order, duplicates,
    gaps, single samples, quaternion norms, directors, units): severity, kind, file, track,
    rows (0-based data rows), column, message. Exit 0 clean, 1 problems (or an unreadable
    file among several), 2 bad arguments or no readable file. (--jobs is accepted for a
    uniform vocabulary; validation runs in one process.)
    """
    from ..io import validate as run_validate
    from ..problems import problems_frame

    ro = o.read_options(locals())
    inputs, read = start(files, input_format, output, **ro.read_kwargs)
    frames, counts = [], {"error": 0, "warning": 0, "info": 0}
    for path in inputs.files:
        try:
            if _format_of(path, read["format"]) == "canonical" and ro.defaults:
                problems = run_validate(path, chunksize=chunksize)  # streamed: memory bounded
            else:
                problems = run_validate(read_input(path, **read))
        except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError, RecursionError, MemoryError,
                ZeroDivisionError, IndexError, AttributeError) as exc:
            text = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
            if not inputs.batch:
                raise typer.Exit(_fail(text))
            say(f"error: {text} (file skipped)")
            inputs.failed[path] = text
            continue
        c = {s: sum(p.severity == s for p in problems) for s in counts}
        for s in counts:
            counts[s] += c[s]
        say(f"{path}: {c['error']} errors, {c['warning']} warnings, {c['info']} notes")
        pf = problems_frame(problems)
        frames.append(pf.assign(file=pf["file"].where(pf["file"].notna(), str(path))))
    if inputs.exit_code == 2:
        raise typer.Exit(2)
    fmt = o.OutputFormat.json if as_json else out_format
    # the file column says which input each problem is from
    import pandas as pd

    frame = pd.concat(frames, ignore_index=True) if len(frames) > 1 else (frames[0] if frames else problems_frame([]))
    if len(frame) or fmt != o.OutputFormat.table or output is not None:
        flex: tuple[str, ...] = ()
        if fmt == o.OutputFormat.table and output is None:
            frame = frame.astype(object).where(frame.notna(), "")
            cols = ["severity", "kind", "track_id", "rows", "column", "message"] + (["file"] if inputs.batch else [])
            frame, flex = (frame if wide else frame[cols]), ("message",)
        emit(frame, fmt, output, title="problems" if inputs.batch else f"problems in {files[0]}", wide=wide,
             command="validate", flex=flex)
    failing = counts["error"] + (counts["warning"] if fail_on == FailOn.warning else 0)
    raise typer.Exit(EXIT_PROBLEMS if failing or inputs.failed else EXIT_OK)


def _fail(text: str) -> int:
    say(f"error: {text}")
    return 2
