"""``spermtrack view FILE -o OUT.rrd``: a rerun recording of tracks."""
from __future__ import annotations

from pathlib import Path

import typer

from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, fail, load_tracks


def _optional_table(name: str, compute):
    """Run an optional analysis; on failure say why on stderr and go on without it."""
    try:
        return compute()
    except ImportError as exc:
        err_console.print(f"note: {name} not available ({exc}); the recording has no {name}")
    except Exception as exc:  # the recording is still useful without it
        err_console.print(f"warning: {name} failed ({type(exc).__name__}: {exc}); the recording has no {name}")
    return None


@app.command()
def view(
    file: Path = typer.Argument(..., help="Track file (canonical CSV/Parquet or any importer)."),
    output: Path = typer.Option(..., "-o", "--output", help="Recording to write (.rrd); open it with `rerun OUT.rrd`."),
    tracks: str = typer.Option(None, "--tracks", help="Comma-separated track ids (default: all)."),
    format: str = typer.Option("auto", "--input-format", help="Importer (auto by suffix/content)."),
    observables: bool = typer.Option(True, "--observables/--no-observables",
                                     help="Estimate the precession axis and psi and draw them."),
    casa: bool = typer.Option(True, "--casa/--no-casa", help="Compute 3D/2D CASA and draw the values."),
    modes: bool = typer.Option(True, "--modes/--no-modes", help="Classify the path mode and label each path."),
    arrow_length: float = typer.Option(None, "--arrow-length",
                                       help="Body-frame arrow length in the track's length unit (default 5 um / 0.1 L)."),
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Report: table, csv or json."),
    report: Path = typer.Option(None, "--report", help="Write the per-track report to .csv/.parquet/.json."),
    max_tracks: int = typer.Option(None, "--max-tracks", min=0, help="Draw at most this many tracks, evenly "
                                   "spaced (the report says which were left out; default: all)."),
    detail_tracks: int = typer.Option(100, "--detail-tracks", min=0, help="With more tracks, all go into a "
                                      "population overview and this many (evenly spaced) get every per-track view."),
) -> None:
    """Rerun recording: head paths (colour = time, labelled with the path mode), body-frame arrows,
    orientation orbits on a sphere with the precession axis, psi / speed / CASA time series, default layout.

    Prints one row per track (viz_status). Exit 0 all drawn, 1 some tracks had problems, 2 bad
    arguments or unreadable file.
    """
    if output.suffix.lower() != ".rrd":
        raise fail(f"{output}: the recording must be a .rrd file")
    data = load_tracks(file, format=format)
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

        obs_table = _optional_table("observables", lambda: import_module("spermtrack.observables").estimate(data))
    if obs_table is None and data.meta.get("simulation"):
        from ..viz.simulation import exact_observables

        obs_table = exact_observables(data)
    if casa:
        from importlib import import_module

        casa_table = _optional_table("CASA", lambda: import_module("spermtrack.casa").casa(data))

    mode_table = None
    if modes:
        from importlib import import_module

        mode_table = _optional_table("path modes", lambda: import_module("spermtrack.classify").classify(data))

    from ..viz import centreline_arrays, log_tracks

    try:
        result = log_tracks(data, output, obs_table, casa_table, modes=mode_table, arrow_length=arrow_length,
                            recording_name=file.name, max_tracks=max_tracks, detail_tracks=detail_tracks,
                            centreline=centreline_arrays(data) or None)
    except OSError as exc:
        raise fail(f"{output}: cannot write the recording ({exc})")
    err_console.print(f"wrote {output} ({len(result)} tracks); open it with: rerun {output}")
    emit(result, out_format, report, title=f"rerun recording {output}")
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


def write_simulation_outputs(simulation, tracks, rrd: Path | None, movie: Path | None,
                             movie_fps: float = 25.0) -> None:
    """Rerun recording and/or MP4 of a simulated swimmer (flagellum, head, lab and body frames)."""
    if rrd is not None:
        from ..viz import log_simulation

        try:
            log_simulation(simulation, rrd, tracks, recording_name=f"spermtrack simulate {tracks.track_ids[0]}")
        except OSError as exc:
            raise fail(f"{rrd}: cannot write the recording ({exc})")
        err_console.print(f"wrote {rrd}; open it with: rerun {rrd}")
    if movie is not None:
        from ..viz import movie_from_simulation

        try:
            info = movie_from_simulation(simulation, movie, tracks, fps=movie_fps)
        except OSError as exc:
            raise fail(f"{movie}: cannot write the movie ({exc})")
        err_console.print(f"wrote {movie} ({info['frames']} frames, {info['width']}x{info['height']}, "
                          f"{info['fps']:g} fps)")
