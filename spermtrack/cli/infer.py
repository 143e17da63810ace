"""``spermtrack infer-asymmetry FILE``: per track, psi and the flagellar-asymmetry verdict."""
from __future__ import annotations

from pathlib import Path

import typer

from . import _io_options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, fail, load_tracks

@app.command("infer-asymmetry")
def infer_asymmetry(
    file: Path = typer.Argument(..., help="Track file (canonical CSV/Parquet or any importer's format)."),
    lut_path: Path = typer.Option(None, "--lut", help="Lookup table (default: the bundled LUT)."),
    model: str = typer.Option(None, "--model", help="Families to use: xyz, kappa, xyz-kpi, xyz-k2pi, xyz-k3pi "
                              "(comma-separated; default all)."),
    best_only: bool = typer.Option(False, "--best", help="Only the best-fitting family per track."),
    beat_hz: float = typer.Option(None, "--beat-hz", help="Beat frequency, Hz (default: from the sidecar, else estimated)."),
    xi1_known: bool = typer.Option(False, "--xi1-known", help="The sign of the beat-plane axis e1 matches the model's "
                                   "(default: unknown; psi1 enters as |psi1-90|)."),
    ci: float = typer.Option(0.9, "--ci", help="Interval coverage."),
    n_boot: int = typer.Option(200, "--n-boot", help="Bootstrap resamples for the psi uncertainties."),
    format: str = o.InputFormat,
    map: str = o.Map,
    fps: float = o.Fps,
    units: str = o.Units,
    time_units: str = o.TimeUnits,
    pixel_size_um: float = o.PixelSize,
    head_axis_forward: bool = o.HeadForward,
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Output: table, csv or json."),
    output: Path = typer.Option(None, "-o", "--output", help="Write results to .csv/.parquet/.json."),
    jobs: int = o.Jobs,
    scheduler: str = o.Scheduler,
) -> None:
    """Per track and model family: asymmetry (B or kappa0) and out-of-plane amplitude (alpha or tau) with
    intervals, a symmetric/asymmetric verdict with its evidence, and the psi used.

    Exit 0 when every track was analysed, 1 when some tracks (or the input) had problems, 2 on bad arguments.
    """
    from ..lut import load
    from ..lut.store import LUTError

    try:
        table = load(lut_path)
    except (LUTError, FileNotFoundError) as exc:
        raise fail(str(exc))
    tracks = load_tracks(file, format=format, **o.import_options(map, fps, units, time_units, pixel_size_um,
                                                                  head_axis_forward, beat_hz))
    for p in tracks.problems:
        err_console.print(str(p), highlight=False)
    err_console.print(f"{file}: {len(tracks)} tracks; LUT {table.path.name if table.path else '(in memory)'} ({', '.join(table.families)})")
    from ..lut.compat import head_mismatch

    for msg in head_mismatch(tracks.meta, table.meta):  # a LUT for another head gives biased answers
        err_console.print(f"warning: {msg}", highlight=False)
    from ..analysis import infer_asymmetry

    try:
        obs, res = infer_asymmetry(tracks, table, beat_frequency=beat_hz, n_boot=n_boot, ci=ci, n_jobs=jobs,
                                   scheduler=scheduler, models=model, xi1_sign="known" if xi1_known else "unknown")
    except ValueError as exc:
        raise fail(str(exc))
    if tracks.centreline is not None and not tracks.centreline.empty:
        res = _with_measured_asymmetry(res, tracks)
    if best_only:
        # one row per track: its best family, or (when no family could be fitted) its first row,
        # whose lut_status says why — a track is never dropped
        fitted = res.groupby("track_id", sort=False)["best_model"].transform("any")
        res = res[res["best_model"] | (~fitted & ~res.duplicated("track_id"))].reset_index(drop=True)
    if output is None and out_format == OutputFormat.table:
        from ..lut.infer import summary_table

        emit(summary_table(res), out_format, None, title=f"asymmetry inference: {file} (90 % intervals; * best-fitting "
             "model; csv/json give every column)")
    else:
        emit(res, out_format, output, title=f"asymmetry inference: {file}")
    bad_obs = (obs["status"] != "ok").any() if "status" in obs else False
    bad_input = any(p.severity == "error" for p in tracks.problems)
    raise typer.Exit(EXIT_PROBLEMS if (bad_obs or bad_input) else EXIT_OK)


def _with_measured_asymmetry(res, tracks):
    """Beside the psi-based inference: the asymmetry measured on the centreline (columns measured_*)."""
    from ..beat.fit import measured_asymmetry

    try:
        meas = measured_asymmetry(tracks)
    except ValueError as exc:
        err_console.print(f"note: no asymmetry measured on the centreline ({exc})", highlight=False)
        return res
    for r in meas.itertuples(index=False):
        err_console.print(f"  {r.track_id}: measured on the centreline: kappa0 = {r.measured_kappa0:.3g} "
                          f"[{r.measured_kappa0_lo:.3g}, {r.measured_kappa0_hi:.3g}] per flagellum length "
                          f"({r.measured_length_um:.3g} um), alpha = {r.measured_alpha:.3g} (95 %)", highlight=False)
    return res.merge(meas, on="track_id", how="left")
