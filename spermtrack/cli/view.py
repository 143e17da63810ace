"""``spermtrack view FILE --rrd OUT.rrd``: a rerun recording of tracks and its per-track report."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import input_files, load_tracks, resolve_inputs
from ._output import atomic_path, check_output, emit


def _optional_table(name: str, compute):
    """Run an optional analysis; on failure say why on stderr and go on without it."""
    try:
        return compute()
    except ImportError as exc:
        say(f"note: {name} not available ({exc}); the recording has no {name}")
    except Exception as exc:  # the recording is still useful without it
        say(f"warning: {name} failed ({type(exc).__name__}: {exc}); the recording has no {name}")
    return None


@app.command()
def view(
    file: Annotated[Path, typer.Argument(help="Track file (canonical CSV/Parquet or any importer; one file).")],
    rrd: Annotated[Path | None, typer.Option(
        "--rrd", help="Recording to write (.rrd); open it with `rerun OUT.rrd`.")] = None,
    output: o.OutputOpt = None,
    report: Annotated[Path | None, typer.Option("--report", hidden=True, help="Deprecated: -o.")] = None,
    tracks: Annotated[str | None, typer.Option("--tracks", help="Comma-separated track ids (default: all).")] = None,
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
    observables: Annotated[bool, typer.Option("--observables/--no-observables",
                                              help="Estimate the precession axis and psi and draw them.")] = True,
    casa: Annotated[bool, typer.Option("--casa/--no-casa", help="Compute 3D/2D CASA and draw the values.")] = True,
    modes: Annotated[bool, typer.Option("--modes/--no-modes",
                                        help="Classify the path mode and label each path.")] = True,
    arrow_length: Annotated[float | None, typer.Option(
        "--arrow-length", parser=o.POSITIVE,
        help="Body-frame arrow length in the track's length unit (default 5 um / 0.1 L).")] = None,
    jobs: o.JobsOpt = 0,
    max_tracks: Annotated[int | None, typer.Option(
        "--max-tracks", parser=o.NON_NEGATIVE_INT, help="Draw at most this many tracks, evenly spaced (the report "
        "says which were left out; default: all).")] = None,
    detail_tracks: Annotated[int, typer.Option(
        "--detail-tracks", parser=o.NON_NEGATIVE_INT, help="With more tracks, all go into a population overview and "
        "this many (evenly spaced) get every per-track view.")] = 100,
    out_format: o.FormatOpt = o.OutputFormat.table,
    wide: o.WideOpt = False,
) -> None:
    """Rerun recording of tracks (--rrd), with a report.

    Head paths (colour = time, labelled with the path mode), body-frame arrows, orientation
    orbits on a sphere with the precession axis, psi / speed / CASA time series, default
    layout. Prints one row per track (viz_status). Exit 0 all drawn, 1 some tracks had
    problems, 2 bad arguments or unreadable file.
    """
    if output is not None and output.suffix.lower() == ".rrd" and rrd is None:
        say(f"note: -o {output}: the recording is now --rrd (-o is the report table); writing it as --rrd")
        rrd, output = output, None
    output = o.either(output, report, "-o", "--report")
    if rrd is None:
        raise fail("--rrd OUT.rrd is required (the recording to write)")
    ro = o.read_options(locals())
    beat = ro.beat_frequency
    paths = resolve_inputs([file])
    if len(paths) != 1:
        raise fail(f"{file}: view takes one track file, this names {len(paths)}")
    ins = input_files(paths[0])
    check_output(rrd, ins, (".rrd",), what="--rrd")
    check_output(output, ins + [rrd])
    if output is not None and output.absolute() == rrd.absolute():
        raise fail(f"-o {output}: is the recording (--rrd)")
    data = load_tracks(paths[0], format=input_format.value,
                       **ro.read_kwargs)
    if tracks:
        wanted = [t.strip() for t in tracks.split(",") if t.strip()]
        missing = [t for t in wanted if t not in set(data.track_ids)]
        if missing:
            raise fail(f"{file}: no track(s) {', '.join(missing)} (the file has {len(data)} tracks: "
                       f"{', '.join(data.track_ids[:10])}{', ...' if len(data) > 10 else ''})")
        data = data.subset(wanted)

    obs_table = casa_table = None
    if observables:
        from importlib import import_module

        obs_table = _optional_table("observables", lambda: import_module("spermtrack.observables").estimate(
            data, beat_frequency=beat, n_jobs=jobs))
    if obs_table is None and data.meta.get("simulation"):
        from ..viz.simulation import exact_observables

        obs_table = exact_observables(data)
    if casa:
        from importlib import import_module

        casa_table = _optional_table("CASA", lambda: import_module("spermtrack.casa").casa(data))

    mode_table = None
    if modes:
        from importlib import import_module

        mode_table = _optional_table("path modes", lambda: import_module("spermtrack.classify").classify(
            data, beat_frequency=beat, n_jobs=jobs))

    from ..status import add_status_codes
    from ..viz import centreline_arrays, log_tracks

    try:
        with atomic_path(rrd) as tmp:
            result = log_tracks(data, tmp, obs_table, casa_table, modes=mode_table, arrow_length=arrow_length,
                                recording_name=file.name, centreline=centreline_arrays(data) or None,
                                max_tracks=max_tracks, detail_tracks=detail_tracks)
    except OSError as exc:
        raise fail(f"{rrd}: cannot write the recording ({exc})")
    say(f"wrote {rrd} ({len(result)} tracks); open it with: rerun {rrd}")
    emit(add_status_codes(result), out_format, output, title=f"rerun recording {rrd}", wide=wide, command="view")
    bad = ~result["viz_status"].str.startswith("ok")
    n_err = sum(p.severity == "error" for p in data.problems)
    raise typer.Exit(EXIT_PROBLEMS if bool(bad.any()) or n_err else EXIT_OK)


# --- `spermtrack simulate --rrd OUT.rrd --movie OUT.mp4` (the options live in simulate.py) ----------

def check_simulation_outputs(rrd: Path | None, movie: Path | None) -> None:
    """Refuse bad output names before the simulation runs (exit 2)."""
    if rrd is not None and rrd.suffix.lower() != ".rrd":
        raise fail(f"{rrd}: --rrd must name a .rrd file")
    if movie is not None and movie.suffix.lower() != ".mp4":
        raise fail(f"{movie}: --movie must name a .mp4 file")
    check_output(rrd, (), (".rrd",), what="--rrd")
    check_output(movie, (), (".mp4",), what="--movie")


def write_simulation_outputs(simulation, tracks, rrd: Path | None, movie: Path | None,
                             movie_fps: float = 25.0) -> None:
    """Rerun recording and/or MP4 of a simulated swimmer (flagellum, head, lab and body frames)."""
    if rrd is not None:
        from ..viz import log_simulation

        try:
            with atomic_path(rrd) as tmp:
                log_simulation(simulation, tmp, tracks, recording_name=f"spermtrack simulate {tracks.track_ids[0]}")
        except OSError as exc:
            raise fail(f"{rrd}: cannot write the recording ({exc})")
        say(f"wrote {rrd}; open it with: rerun {rrd}")
    if movie is not None:
        from ..viz import movie_from_simulation

        try:
            with atomic_path(movie) as tmp:
                info = movie_from_simulation(simulation, tmp, tracks, fps=movie_fps)
        except OSError as exc:
            raise fail(f"{movie}: cannot write the movie ({exc})")
        say(f"wrote {movie} ({info['frames']} frames, {info['width']}x{info['height']}, "
                          f"{info['fps']:g} fps)")
