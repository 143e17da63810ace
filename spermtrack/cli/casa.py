"""``spermtrack casa FILES``: 3D and 2D CASA, their deviations and class agreement."""
from __future__ import annotations

import warnings
from enum import Enum
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import count_tracks, each_input, guarded, partitions_note, start, streamed, with_source
from ._output import emit
from ._progress import StageProgress


class CasaMode(str, Enum):
    default = "default"
    opencasa = "opencasa"


class ProgressiveVelocity(str, Enum):
    VAP = "VAP"
    VSL = "VSL"


def parse_view_axis(text: str):
    """``"x"``, ``"y"``, ``"z"`` or three comma-separated finite numbers (``"0,1,1"``), not all zero."""
    import math

    text = text.strip()
    if text.lower() in ("x", "y", "z"):
        return text.lower()
    try:
        vec = [float(v) for v in text.split(",")]
    except ValueError:
        vec = []
    if len(vec) != 3 or not all(math.isfinite(v) for v in vec) or not any(vec):
        raise fail(f"--view-axis must be x, y, z or three comma-separated finite numbers (not all 0), got {text!r}")
    return vec


def long_table(table):
    """Per-track CASA table -> one row per track and parameter (terminal view)."""
    import pandas as pd

    from ..casa import PARAMETERS

    units = table.attrs.get("units", {})
    lead = ["source", "track_id"] if "source" in table.columns else ["track_id"]
    rows = [{**{k: r[k] for k in lead}, "parameter": p, "unit": units.get(f"{p}_3d", ""),
             "3D": r[f"{p}_3d"], "2D": r[f"{p}_2d"], "deviation": r[f"{p}_dev"]}
            for r in table.to_dict(orient="records") if f"{PARAMETERS[0]}_3d" in r for p in PARAMETERS]
    return pd.DataFrame(rows, columns=lead + ["parameter", "unit", "3D", "2D", "deviation"])


@app.command()
def casa(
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
    window_s: Annotated[float | None, typer.Option(
        "--window-s", parser=o.POSITIVE, help="Averaging window [s] (beats for dimensionless tracks). "
        "Default: one beat period if known, else 1/6 s; opencasa: 4 frames.")] = None,
    view_axis: Annotated[str, typer.Option("--view-axis", help="Viewing direction of the 2D projection: "
                                           "x, y, z or 'nx,ny,nz'.")] = "z",
    mode: Annotated[CasaMode, typer.Option("--mode", help="Parameter definitions: default or opencasa "
                                           "(openCASA's).")] = CasaMode.default,
    progressive: Annotated[ProgressiveVelocity, typer.Option(
        "--progressive-velocity", case_sensitive=False,
        help="Velocity that grades progressive motility.")] = ProgressiveVelocity.VAP,
    jobs: o.JobsOpt = 0,
    scheduler: o.SchedulerOpt = None,
    out_format: o.FormatOpt = o.OutputFormat.table,
    output: o.OutputOpt = None,
    wide: o.WideOpt = False,
) -> None:
    """3D and 2D CASA per track, their deviations and grades.

    VCL VSL VAP [um/s], LIN STR WOB, ALH [um], BCF [Hz] in 3D and on a 2D projection,
    (2D-3D)/3D deviations, WHO grade and hyperactivation from each. Exit 0 ok, 1 some tracks
    or files had problems, 2 unusable arguments or no readable input.
    """
    from ..casa import casa as run_casa
    from ..casa.driver import CLASS_COLUMNS
    from ..parallel import map_track_partitions
    from ..status import add_status_codes

    ro = o.read_options(locals())
    preset, beat = ro.species, ro.beat_frequency
    axis = parse_view_axis(view_axis)
    # --fps is an import option (time = frame / fps) and the CASA sampling rate
    inputs, read = start(files, input_format, output,
                         **ro.read_kwargs)
    frames, n_bad = [], 0
    with StageProgress(len(inputs.files)) as bar:
        for path, tracks in each_input(inputs, stream=True, **read):
            with guarded(inputs, path):
                bar.start_file(path.name, count_tracks(tracks), "CASA")
                kw = dict(fps=fps, window_s=window_s, view_axis=axis, mode=mode.value,
                          thresholds={"progressive_velocity": progressive.value}, species=preset)
                try:
                    with warnings.catch_warnings(record=True) as caught:
                        warnings.simplefilter("always")
                        if streamed(tracks):  # a large file, read partition by partition
                            table = map_track_partitions(run_casa, tracks, n_jobs=jobs, scheduler=scheduler,
                                                         progress=bar.progress, **kw)[0]
                        else:
                            table = run_casa(tracks, n_jobs=jobs, scheduler=scheduler, **kw)
                except ValueError as exc:
                    inputs.skip(path, f"{path}: {exc}")
                    continue
                for w in caught:
                    say(f"note: {path}: {w.message}")
                table = add_status_codes(table)
                bad = table[table["casa_status"] != "ok"]
                n_bad += len(bad)
                fps_txt = f"{table['fps'].iloc[0]:g}" if len(table) else "nan"
                say(f"{path}: {len(table)} tracks, fps {table.attrs.get('fps_source')} ({fps_txt}), mode {mode.value}, "
                    f"view along {view_axis}; {len(bad)} with problems"
                    + partitions_note(tracks))
                for row in bad.itertuples(index=False):
                    say(f"  track {row.track_id}: {row.casa_status}")
                frames.append((path, table))
    if inputs.exit_code == 2:
        raise typer.Exit(2)
    table = with_source(frames)
    if output is None and out_format == o.OutputFormat.table and not wide:
        # 40 columns do not fit a terminal: one row per track and parameter, then the classes
        lt = long_table(table)
        emit(lt if inputs.batch else lt.drop(columns="source", errors="ignore"), out_format, None,
             title="CASA (deviation = (2D-3D)/3D)" if inputs.batch else f"CASA of {files[0]} (deviation = (2D-3D)/3D)")
        cls = (["source"] if inputs.batch else []) + ["track_id", "casa_status_code", "window_s"] + CLASS_COLUMNS
        emit(table[[c for c in cls if c in table.columns]], out_format, None, title="motility classes, 3D vs 2D")
    else:
        emit(table, out_format, output, title="CASA", wide=wide, command="casa")
    raise typer.Exit(EXIT_PROBLEMS if (n_bad or inputs.failed) else EXIT_OK)
