"""``spermtrack beat FILE``: the flagellar beat from a centreline (SpermQ-MF exports).

Per cell by default (beat and roll frequencies with a status, wavenumber, amplitude, static
curvature, out-of-plane ratio); ``--per-beat`` one row per cell per beat; ``--fit`` adds the
waveform-model fits; ``--kymographs DIR`` writes body-frame kymograph PNGs; ``--movie OUT.mp4``
a lab/body-frame movie of the recorded cell.
"""
from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import Inputs, each_input, guarded, source_names, start, with_source
from ._output import atomic_path, check_output, emit
from ._progress import StageProgress

#: Columns of the terminal table (csv/json/-o give all).
TABLE_COLUMNS = ["source", "track_id", "beat_frequency_hz", "beat_status_code", "roll_hz", "roll_per_beat_deg",
                 "lab_peak_hz",
                 "wavelength_um", "amplitude_slope", "out_of_plane_ratio", "mean_curvature_per_um",
                 "xyz_A", "xyz_alpha", "kappa_kappa0", "kappa_kappa0_lo", "kappa_kappa0_hi", "kappa_A_kappa",
                 "beat_note"]


class FitModel(str, Enum):
    xyz = "xyz"
    kappa = "kappa"
    both = "both"


def parse_range(text: str | None, name: str) -> tuple[float, float] | None:
    """``"LO:HI"`` -> (lo, hi) with 0 <= lo < hi, or exit 2."""
    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise fail(f"{name} must be LO:HI (two numbers), got {text!r}")
    if not 0 <= lo < hi:
        raise fail(f"{name} must have 0 <= LO < HI, got {text!r}")
    return lo, hi


def _with_fits(table, tracks, fit: str, kw: dict):
    from ..beat import fit_kappa, fit_xyz

    for model, fn in (("xyz", fit_xyz), ("kappa", fit_kappa)):
        if fit in (model, "both"):
            extra = {"band_hz": kw["band_hz"]} if model == "kappa" else {}
            f = fn(tracks, **{k: v for k, v in kw.items() if k != "band_hz"}, **extra)
            f = f.drop(columns=["model"]).rename(columns=lambda c: c if c == "track_id" else f"{model}_{c}")
            table = table.merge(f, on="track_id", how="left")
    return table


def _movies(tracks, path: Path, movie: Path, movie_dir: bool, prefix: str, every: int, inputs: Inputs) -> int:
    """The movies of one input: OUT.mp4 (its first cell with a centreline) or one per cell in a folder.

    A cell that cannot be drawn is reported on stderr and counted (returned; the command exits 1);
    the others are written. With one input and OUT.mp4 a failure exits 2.
    """
    from ..viz.centreline import centreline_arrays, file_part, movie_from_tracks

    cells = list(centreline_arrays(tracks))
    if not movie_dir:
        if len(cells) > 1:
            say(f"note: --movie {movie}: the movie shows {cells[0]} only ({len(cells)} cells with a centreline; "
                "--movie FOLDER writes one per cell)")
        cells, targets = cells[:1], [movie]
    else:
        movie.mkdir(parents=True, exist_ok=True)
        targets = [movie / f"{prefix}{file_part(tid)}.mp4" for tid in cells]
    n_failed = 0
    for tid, target in zip(cells, targets):
        try:
            with atomic_path(target) as tmp:
                info = movie_from_tracks(tracks, tmp, track_id=tid, every=every)
        except (OSError, ValueError) as exc:
            text = f"{path}: track {tid}: no movie ({target}: {exc})"
            if not inputs.batch and not movie_dir:
                raise fail(text)
            say(f"error: {text}")
            n_failed += 1
            continue
        say(f"wrote {target} ({info['frames']} frames)")
    return n_failed


@app.command()
def beat(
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
    per_beat: Annotated[bool, typer.Option("--per-beat", help="One row per cell per beat instead of per cell.")] = False,
    fit: Annotated[FitModel | None, typer.Option(
        "--fit", help="Waveform-model fit (columns xyz_*, kappa_*).")] = None,
    kymographs: Annotated[Path | None, typer.Option(
        "--kymographs", help="Write body-frame kymograph PNGs into this folder, created if missing: "
                          "<track>_kymograph.png, with several inputs <source>_<track>_kymograph.png.")] = None,
    movie: Annotated[Path | None, typer.Option(
        "--movie", help="MP4 of the recorded cell, lab and body frame: OUT.mp4 (one input, its first cell with a "
                        "centreline), or a folder (created if missing): one movie per cell, <track>.mp4, with several "
                        "inputs <source>_<track>.mp4.")] = None,
    movie_every: Annotated[int, typer.Option(
        "--movie-every", parser=o.COUNT, help="Draw every N-th recorded frame in the movies.")] = 1,
    axis_window: Annotated[str, typer.Option("--axis-window", help="Arc window LO:HI [um] of the head-axis fit.")
                           ] = "2.5:10",
    plane_window: Annotated[str, typer.Option("--plane-window", help="Arc window LO:HI [um] of the beat plane.")
                            ] = "2.5:45",
    jobs: o.JobsOpt = 0,
    out_format: o.FormatOpt = o.OutputFormat.table,
    output: o.OutputOpt = None,
    wide: o.WideOpt = False,
) -> None:
    """Flagellar beat and roll per cell from its centreline.

    Body-frame beat frequency [Hz], roll, wavenumber, amplitude, static curvature [1/um] and
    out-of-plane ratio of every cell with a centreline, each with a status (never a silent
    band-edge answer). Exit 0 all ok, 1 some cell's beat is not ok (see beat_status /
    beat_note) or a file could not be read, 2 unusable arguments or no readable input.
    """
    from ..beat import beat_analysis
    from ..beat import kymographs as kymo
    from ..beat import per_beat as run_per_beat
    from ..status import add_status_codes

    ro = o.read_options(locals())
    windows: dict[str, Any] = {"axis_window_um": parse_range(axis_window, "--axis-window"),
               "plane_window_um": parse_range(plane_window, "--plane-window")}
    inputs, read = start(files, input_format, output, **ro.read_kwargs)
    movie_dir = movie is not None and movie.suffix.lower() != ".mp4"
    if movie is not None and not movie_dir:
        if inputs.batch:
            raise fail(f"--movie {movie}: {len(inputs.files)} inputs give one movie per cell: name a folder")
        check_output(movie, inputs.all_inputs(), (".mp4",), what="--movie")
    for folder, what in ((kymographs, "--kymographs"), (movie if movie_dir else None, "--movie")):
        if folder is not None and folder.exists() and not folder.is_dir():
            raise fail(f"{what} {folder}: is a file; name a folder")
    prefixes = dict(zip(inputs.files, [f"{n}_" if inputs.batch else "" for n in source_names(inputs.files)]))
    if "axis_fit" in ro.imports:  # the same head axis for the import and the beat analysis
        windows["axis_fit"] = ro.imports["axis_fit"]
    kw: dict[str, Any] = {"band_hz": ro.beat_band, **windows}
    frames, n_bad = [], 0
    with StageProgress(len(inputs.files)) as bar:
        for path, tracks in each_input(inputs, **read):
            with guarded(inputs, path):
                bar.start_file(path.name, len(tracks), "flagellar beat")
                if tracks.centreline is None or tracks.centreline.empty:
                    text = (f"{path}: no flagellum centreline (spermtrack beat needs a SpermQ-MF export or a table "
                            "converted from one)")
                    inputs.skip(path, text)
                    continue
                try:
                    cells = beat_analysis(tracks, **kw)
                    table = run_per_beat(tracks, **kw) if per_beat else cells
                    if fit and not per_beat:
                        table = _with_fits(table, tracks, fit.value, kw)
                except ValueError as exc:  # one input's failure never stops a batch
                    inputs.skip(path, f"{path}: {exc}")
                    continue
                bad = cells[cells["beat_status"] != "ok"]
                n_bad += len(bad)
                say(f"{path}: {len(cells)} cells, {len(cells) - len(bad)} with a confident beat")
                for row in bad.itertuples(index=False):
                    say(f"  {row.track_id}: beat {row.beat_status} ({row.beat_note})")
                if kymographs is not None:
                    from ..viz.centreline import kymograph_pngs

                    for p in kymograph_pngs(kymo(tracks, **windows), kymographs, prefix=prefixes[path]):
                        say(f"wrote {p}")
                if movie is not None:
                    n_bad += _movies(tracks, path, movie, movie_dir, prefixes[path], movie_every, inputs)
                frames.append((path, add_status_codes(table)))
    if inputs.exit_code == 2:
        raise typer.Exit(2)
    table = with_source(frames)
    if output is None and out_format == o.OutputFormat.table and not per_beat and not wide:
        shown = [c for c in TABLE_COLUMNS if c in table.columns and (c != "source" or inputs.batch)]
        emit(table[shown], out_format, None, flex=("beat_note",),
             title=f"{'flagellar beat' if inputs.batch else files[0]}: (--format csv|json or -o FILE give all "
                   f"{table.shape[1]} columns)")
    else:
        emit(table, out_format, output, title="flagellar beat", wide=wide, command="beat")
    raise typer.Exit(EXIT_PROBLEMS if n_bad or inputs.failed else EXIT_OK)
