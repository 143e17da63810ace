"""``spermtrack beat FILE``: the flagellar beat from a centreline (SpermQ-MF exports).

Per cell by default (beat and roll frequencies with a status, wavenumber, amplitude, static
curvature, out-of-plane ratio); ``--per-beat`` one row per cell per beat; ``--fit`` adds the
waveform-model fits; ``--kymographs DIR`` writes body-frame kymograph PNGs; ``--movie OUT.mp4``
a lab/body-frame movie of the recorded cell.
"""
from __future__ import annotations

from pathlib import Path

import typer

from . import _io_options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, fail, load_tracks

#: Columns of the terminal table (csv/json/-o give all).
TABLE_COLUMNS = ["track_id", "beat_frequency_hz", "beat_status", "roll_hz", "roll_per_beat_deg", "lab_peak_hz",
                 "wavelength_um", "amplitude_slope", "out_of_plane_ratio", "mean_curvature_per_um",
                 "xyz_A", "xyz_alpha", "kappa_kappa0", "kappa_kappa0_lo", "kappa_kappa0_hi", "kappa_A_kappa",
                 "beat_note"]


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


@app.command()
def beat(
    file: Path = typer.Argument(..., help="Track file with a flagellum centreline (SpermQ-MF export, or a "
                                          "converted table with its .centreline.parquet)."),
    format: str = o.InputFormat,
    fps: float = o.Fps,
    band: str = typer.Option(None, "--band", help="Beat search band LO:HI in Hz (default: the species preset, "
                                                  "else 5:80)."),
    species: str = typer.Option(None, "--species", help="Species preset for the default band (human, sea_urchin)."),
    per_beat: bool = typer.Option(False, "--per-beat", help="One row per cell per beat instead of per cell."),
    fit: str = typer.Option(None, "--fit", help="Waveform-model fit: xyz, kappa or both (columns xyz_*, kappa_*)."),
    kymographs: Path = typer.Option(None, "--kymographs", help="Write body-frame kymograph PNGs into this folder."),
    movie: Path = typer.Option(None, "--movie", help="Write an MP4 of the recorded cell (lab and body frame)."),
    axis_window: str = typer.Option("2.5:10", "--axis-window", help="Arc window LO:HI [um] of the head-axis fit."),
    plane_window: str = typer.Option("2.5:45", "--plane-window", help="Arc window LO:HI [um] of the beat plane."),
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Output: table, csv or json."),
    output: Path = typer.Option(None, "-o", "--output", help="Write results to .csv/.parquet/.json."),
) -> None:
    """Body-frame beat frequency, roll, wavenumber, amplitude, static curvature and out-of-plane ratio of
    every cell with a centreline, each with a status (never a silent band-edge answer). Exit 0 all ok,
    1 some cell's beat is not ok (see beat_status / beat_note), 2 unusable arguments or file."""
    if fit is not None and fit not in ("xyz", "kappa", "both"):
        raise fail(f"--fit must be xyz, kappa or both, got {fit!r}")
    if output is not None and output.suffix.lower() not in (".csv", ".parquet", ".pq", ".json"):
        raise fail(f"{output}: output suffix must be .csv, .parquet or .json")
    if movie is not None and movie.suffix.lower() != ".mp4":
        raise fail(f"{movie}: --movie must name a .mp4 file")
    band_hz = parse_range(band, "--band")
    windows = {"axis_window_um": parse_range(axis_window, "--axis-window"),
               "plane_window_um": parse_range(plane_window, "--plane-window")}
    options = {"fps": fps} if fps else {}
    if band_hz is not None and format in ("auto", "spermq-mf") and str(file).lower().endswith("_coordx.txt"):
        options["band_hz"] = band_hz
    tracks = load_tracks(file, format=format, **options)
    if species:
        tracks.meta["species"] = species
    if tracks.centreline is None or tracks.centreline.empty:
        raise fail(f"{file}: no flagellum centreline (spermtrack beat needs a SpermQ-MF export or a table "
                   "converted from one)")
    from ..beat import beat_analysis, kymographs as kymo
    from ..beat import per_beat as run_per_beat

    kw = {"band_hz": band_hz, **windows}
    try:
        cells = beat_analysis(tracks, **kw)
        table = run_per_beat(tracks, **kw) if per_beat else cells
        if fit and not per_beat:
            table = _with_fits(table, tracks, fit, kw)
    except ValueError as exc:
        raise fail(f"{file}: {exc}")
    bad = cells[cells["beat_status"] != "ok"]
    err_console.print(f"{file}: {len(cells)} cells, {len(cells) - len(bad)} with a confident beat", highlight=False)
    for row in bad.itertuples(index=False):
        err_console.print(f"  {row.track_id}: beat {row.beat_status} ({row.beat_note})", highlight=False)
    if kymographs is not None:
        from ..viz.centreline import kymograph_pngs

        for p in kymograph_pngs(kymo(tracks, **windows), kymographs):
            err_console.print(f"wrote {p}", highlight=False)
    if movie is not None:
        from ..viz.centreline import movie_from_tracks

        try:
            info = movie_from_tracks(tracks, movie)
        except (OSError, ValueError) as exc:
            raise fail(f"{movie}: {exc}")
        err_console.print(f"wrote {movie} ({info['frames']} frames)", highlight=False)
    if output is None and out_format == OutputFormat.table and not per_beat:
        emit(table[[c for c in TABLE_COLUMNS if c in table.columns]], out_format, None,
             title=f"{file}: flagellar beat (--format csv|json or -o FILE give all {table.shape[1]} columns)")
    else:
        emit(table, out_format, output, title=f"flagellar beat of {file}")
    raise typer.Exit(EXIT_PROBLEMS if len(bad) else EXIT_OK)
