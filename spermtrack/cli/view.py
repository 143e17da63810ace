"""``spermtrack view FILES --rrd OUT.rrd``: a rerun recording of tracks and its per-track report.

Several inputs (files, a directory, a glob) go into one recording, each below its own entity
path (``/world/<source>/<track>/...``, <source> the file's stem); the report has a ``source`` column.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import Inputs, each_input, guarded, resolve_inputs, source_names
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
    files: o.Files,
    rrd: Annotated[Path | None, typer.Option(
        "--rrd", help="Recording to write (.rrd); open it with `rerun OUT.rrd`.")] = None,
    output: o.OutputOpt = None,
    report: Annotated[Path | None, typer.Option("--report", hidden=True, help="Deprecated: -o.")] = None,
    tracks: Annotated[str | None, typer.Option(
        "--tracks", help="Comma-separated track ids (default: all; several inputs: each id in at least one).")] = None,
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
    orbits on a sphere with the precession axis, psi / speed / CASA time series, the imported
    centreline (lab and body frame), default layout. Several inputs: one recording, each input
    below /world/<source>/... Prints one row per track (viz_status; source with several inputs).
    Exit 0 all drawn, 1 some tracks or inputs had problems, 2 bad arguments or no readable input.
    """
    if output is not None and output.suffix.lower() == ".rrd" and rrd is None:
        say(f"note: -o {output}: the recording is now --rrd (-o is the report table); writing it as --rrd")
        rrd, output = output, None
    output = o.either(output, report, "-o", "--report")
    if rrd is None:
        raise fail("--rrd OUT.rrd is required (the recording to write)")
    ro = o.read_options(locals())
    beat = ro.beat_frequency
    inputs = Inputs(resolve_inputs(files))
    ins = inputs.all_inputs()
    check_output(rrd, ins, (".rrd",), what="--rrd")
    check_output(output, ins + [rrd])
    if output is not None and output.absolute() == rrd.absolute():
        raise fail(f"-o {output}: is the recording (--rrd)")
    wanted = [t.strip() for t in tracks.split(",") if t.strip()] if tracks else []
    names = dict(zip(inputs.files, source_names(inputs.files)))
    sources, found, n_err = [], set(), 0
    for path, data in each_input(inputs, format=input_format.value, **ro.read_kwargs):
        with guarded(inputs, path):
            if wanted:
                here = [t for t in wanted if t in set(data.track_ids)]
                found.update(here)
                if not inputs.batch and len(here) < len(wanted):
                    missing = [t for t in wanted if t not in here]
                    raise fail(f"{path}: no track(s) {', '.join(missing)} (the file has {len(data)} tracks: "
                               f"{', '.join(data.track_ids[:10])}{', ...' if len(data) > 10 else ''})")
                if not here:
                    say(f"note: {path}: none of the --tracks ids (not drawn)")
                    continue
                data = data.subset(here)
            sources.append((path, _source(names[path], data, beat, jobs, observables, casa, modes,
                                          max_tracks, detail_tracks)))
            n_err += sum(p.severity == "error" for p in data.problems)
    if wanted and inputs.batch and (missing := [t for t in wanted if t not in found]):
        raise fail(f"--tracks: no input has track(s) {', '.join(missing)}")
    if inputs.exit_code == 2:
        raise typer.Exit(2)
    if not sources:
        raise fail("nothing to draw")

    from ..status import add_status_codes
    from ..viz import log_sources, log_tracks

    try:
        with atomic_path(rrd) as tmp:
            if inputs.batch:
                result = log_sources([s for _, s in sources], tmp, arrow_length=arrow_length,
                                     recording_name=rrd.stem, max_tracks=max_tracks, detail_tracks=detail_tracks)
                by_name = {s.name: str(path) for path, s in sources}
                result = result.assign(source=result["source"].map(by_name))
                result = result[[c for c in result.columns if c != "source"] + ["source"]]
            else:
                s = sources[0][1]
                result = log_tracks(s.tracks, tmp, s.observables, s.casa, modes=s.modes, arrow_length=arrow_length,
                                    recording_name=files[0].name, centreline=s.centreline or None,
                                    max_tracks=max_tracks, detail_tracks=detail_tracks)
    except OSError as exc:
        raise fail(f"{rrd}: cannot write the recording ({exc})")
    say(f"wrote {rrd} ({len(result)} tracks{f' from {len(sources)} inputs' if inputs.batch else ''}); "
        f"open it with: rerun {rrd}")
    result = add_status_codes(result)
    if inputs.batch and output is None and out_format == o.OutputFormat.table:
        from ._output import display_sources

        result = result.assign(source=display_sources(result["source"]))
        result = result[["source"] + [c for c in result.columns if c != "source"]]  # the terminal: which input first
    emit(result, out_format, output, title=f"rerun recording {rrd}", wide=wide, command="view")
    bad = ~result["viz_status"].str.startswith("ok")
    raise typer.Exit(EXIT_PROBLEMS if bool(bad.any()) or n_err or inputs.failed else EXIT_OK)


def _source(name: str, data, beat: float | None, jobs: int, observables: bool, casa: bool, modes: bool,
            max_tracks: int | None = None, detail_tracks: int | None = None):
    """One input of the recording with the result tables asked for (each optional one may fail: said why).

    Each table is computed only for the tracks that show it (:func:`spermtrack.viz.drawing_plan`):
    observables and CASA for the tracks drawn in detail, path modes for every drawn track (the
    population overview is coloured by mode); of 10,000 tracks with the default 100 in detail,
    that skips about 12 ms of CPU per track.
    """
    from importlib import import_module

    from ..viz import RecordingSource, centreline_arrays, drawing_plan

    drawn, detailed, _ = drawing_plan(data.track_ids, max_tracks, detail_tracks)

    def only(ids):
        return data if len(ids) == len(data) else data.subset(ids)

    obs_table = casa_table = mode_table = None
    if observables and detailed:
        obs_table = _optional_table("observables", lambda: import_module("spermtrack.observables").estimate(
            only(detailed), beat_frequency=beat, n_jobs=jobs))
    if obs_table is None and data.meta.get("simulation"):
        from ..viz.simulation import exact_observables

        obs_table = exact_observables(data)
    if casa and detailed:
        casa_table = _optional_table("CASA", lambda: import_module("spermtrack.casa").casa(only(detailed)))
    if modes and drawn:
        mode_table = _optional_table("path modes", lambda: import_module("spermtrack.classify").classify(
            only(drawn), beat_frequency=beat, n_jobs=jobs))
    return RecordingSource(name, data, obs_table, casa_table, mode_table, centreline_arrays(data) or None)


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
