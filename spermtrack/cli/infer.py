"""``spermtrack infer-asymmetry FILES``: per track, psi and the flagellar-asymmetry verdict."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, app, fail, say
from ._inputs import count_tracks, each_input, guarded, partitions_note, start, streamed, with_source
from ._output import emit
from ._progress import StageProgress


if TYPE_CHECKING:  # loaded on first use: `spermtrack --help` must not pay for them
    import pandas as pd


def best_rows(res: pd.DataFrame) -> pd.DataFrame:
    """One row per track: the best-supported family (highest ``family_weight`` when the inference
    gives weights, else its ``best_model``), or, when no family could be fitted, the track's first
    row, whose ``lut_status`` says why (a track is never dropped)."""
    import pandas as pd
    if res.empty:
        return res
    if "family_weight" in res.columns:
        from ..lut.infer import best_family  # the inference's own choice: the largest family weight

        out = best_family(res)
        out.attrs = dict(res.attrs)
        return out
    else:
        best = res[res["best_model"].astype(bool)]
    best = best.drop_duplicates("track_id")
    missing = res[~res["track_id"].isin(best["track_id"])].drop_duplicates("track_id")
    order = {t: i for i, t in enumerate(pd.unique(res["track_id"]))}
    out = pd.concat([best, missing]).sort_values("track_id", key=lambda s: s.map(order), kind="stable")
    out = out.reset_index(drop=True)
    out.attrs = dict(res.attrs)
    return out


def _interval(name: object, v: float, lo: float, hi: float) -> str:
    import numpy as np
    if not np.isfinite(v):
        return ""
    return f"{name}={v:.2g} [{lo:.2g}, {hi:.2g}]"


def weights_text(res: pd.DataFrame) -> dict:
    """track_id -> "family weight, ..." (largest first), when the inference gives weights."""
    import numpy as np
    if "family_weight" not in res.columns:
        return {}
    out = {}
    for tid, g in res.groupby("track_id", sort=False):
        g = g.sort_values("family_weight", ascending=False)
        out[tid] = ", ".join(f"{m} {w:.2f}" for m, w in zip(g["model"], g["family_weight"]) if np.isfinite(w))
    return out


def with_weights(best: pd.DataFrame, res: pd.DataFrame) -> pd.DataFrame:
    """``best`` with a ``weight_<family>`` column per family when the inference gives weights."""
    if "family_weight" not in res.columns or best.empty:
        return best
    w = res.pivot_table(index="track_id", columns="model", values="family_weight", sort=False, dropna=False)
    out = best.merge(w.add_prefix("weight_").reset_index(), on="track_id", how="left")
    out.attrs = dict(best.attrs)
    return out


def terminal_view(best: pd.DataFrame, res: pd.DataFrame, batch: bool) -> pd.DataFrame:
    """The one-row-per-track terminal table: family, verdict, asymmetry with interval, weights, status."""
    import pandas as pd
    weights = weights_text(res)
    rows = []
    for r in best.to_dict(orient="records"):
        row = {"source": r.get("source", ""), "track_id": r["track_id"], "family": r["model"],
               "verdict": r["verdict"],
               "asymmetry": _interval(r["asymmetry_param"], r["asymmetry"], r["asymmetry_lo"], r["asymmetry_hi"])}
        if "measured_kappa0" in r:  # measured on the centreline, beside the inference from psi
            row["measured"] = _interval("kappa0", r["measured_kappa0"], r["measured_kappa0_lo"],
                                        r["measured_kappa0_hi"])
        if weights:
            row["weights"] = weights.get(r["track_id"], "")
        row.update({"p_sym": r["p_symmetric"], "status_code": r.get("lut_status_code", ""),
                    "out_of_plane": _interval(r["out_of_plane_param"], r["out_of_plane"], r["out_of_plane_lo"],
                                              r["out_of_plane_hi"]),
                    "status": r["lut_status"]})
        rows.append(row)
    df = pd.DataFrame(rows)
    return df if batch else df.drop(columns="source", errors="ignore")


@app.command("infer-asymmetry")
def infer_asymmetry(
    files: o.Files,
    lut_path: Annotated[Path | None, typer.Option("--lut", help="Lookup table (default: the bundled LUT).")] = None,
    model: Annotated[str | None, typer.Option(
        "--model", help="Families to use: xyz, kappa, xyz-kpi, xyz-k2pi, xyz-k3pi (comma-separated; default all).")] = None,
    all_families: Annotated[bool, typer.Option(
        "--all-families", help="One row per track and family (default: the best-supported family only).")] = False,
    best_only: Annotated[bool, typer.Option("--best", hidden=True, help="Deprecated: now the default.")] = False,
    xi1_known: Annotated[bool, typer.Option(
        "--xi1-known", help="The sign of the beat-plane axis e1 matches the model's (default: unknown; psi1 "
        "enters as |psi1-90|).")] = False,
    ci: Annotated[float, typer.Option("--ci", parser=o.FRACTION, help="Interval coverage, in (0, 1).")] = 0.9,
    n_boot: Annotated[int, typer.Option("--n-boot", parser=o.NON_NEGATIVE_INT,
                                        help="Bootstrap resamples for the psi uncertainties (0: none).")] = 200,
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
    scheduler: o.SchedulerOpt = None,
    out_format: o.FormatOpt = o.OutputFormat.table,
    output: o.OutputOpt = None,
    wide: o.WideOpt = False,
) -> None:
    """Flagellar asymmetry per track from psi (lookup table).

    Per track the best-supported model family (--all-families: every family), the asymmetry
    (B or kappa0) and out-of-plane amplitude (alpha or tau) with intervals, a symmetric /
    asymmetric verdict with its evidence, and the psi used. Exit 0 when every track was
    analysed, 1 when some tracks, rows or files had problems, 2 on bad arguments.
    """
    from ..lut import infer, load
    from ..lut.store import LUTError
    from ..observables import estimate
    from ..status import add_status_codes

    if all_families and best_only:
        raise fail("--best and --all-families exclude each other")
    ro = o.read_options(locals())
    beat = ro.beat_frequency
    try:
        table = load(lut_path)
    except (LUTError, FileNotFoundError, ValueError, KeyError) as exc:
        raise fail(f"--lut: {exc}")
    inputs, read = start(files, input_format, output,
                         **ro.read_kwargs)
    from ..analysis import infer_asymmetry, infer_asymmetry_partitions
    from ..lut.compat import head_mismatch
    from ..lut.infer import summary_table
    from ..parallel import parallel_worth_it

    frames: list = []
    views: list = []
    problems = False
    with StageProgress(len(inputs.files)) as bar:
        for path, tracks in each_input(inputs, stream=True, **read):
            with guarded(inputs, path):
                is_streamed = streamed(tracks)  # a large file, read partition by partition
                n_tracks = count_tracks(tracks)
                file_problems = [] if is_streamed else tracks.problems
                for p in file_problems:
                    say(str(p))
                lut_name = table.path.name if table.path is not None else "(in memory)"
                say(f"{path}: {n_tracks} tracks; LUT {lut_name} ({', '.join(table.families)})"
                    + partitions_note(tracks))
                for msg in head_mismatch(tracks.meta, table.meta):  # a LUT for another head gives biased answers
                    say(f"warning: {path}: {msg}")
                bar.start_file(path.name, n_tracks, "observables")
                xi1_sign = "known" if xi1_known else "unknown"
                try:
                    if is_streamed:  # observables and inference partition by partition (in workers with --jobs)
                        bar.stage("observables and inference")
                        obs, res, file_problems = infer_asymmetry_partitions(
                            tracks, table, beat_frequency=beat, n_boot=n_boot, ci=ci, n_jobs=jobs,
                            scheduler=scheduler, progress=bar.progress, models=model, xi1_sign=xi1_sign)
                        for p in file_problems:
                            say(str(p))
                    elif parallel_worth_it(tracks, jobs, scheduler):  # both in workers or on the cluster, by
                        # whole tracks (the inference costs the most)
                        bar.stage("observables and inference" + (" (Dask)" if scheduler is not None else ""))
                        obs, res = infer_asymmetry(tracks, table, beat_frequency=beat, n_boot=n_boot, ci=ci,
                                                   n_jobs=jobs, scheduler=scheduler, progress=bar.progress,
                                                   models=model, xi1_sign=xi1_sign)
                    else:
                        obs = estimate(tracks, beat_frequency=beat, n_boot=n_boot, ci=ci, n_jobs=jobs,
                                       progress=bar.progress)
                        bar.stage("lookup-table inference")
                        res = infer(obs, table, models=model, ci=ci, xi1_sign=xi1_sign)
                except ValueError as exc:  # one input's failure never stops a batch
                    inputs.skip(path, str(exc) if str(path) in str(exc) else f"{path}: {exc}")
                    continue
                problems |= bool((obs["status"] != "ok").any()) if "status" in obs else False
                problems |= any(p.severity == "error" for p in file_problems)
                centreline = getattr(tracks, "centreline", None)
                if centreline is not None and not centreline.empty:
                    res = _with_measured_asymmetry(res, tracks)
                res = add_status_codes(res)
                frames.append((path, res if all_families else with_weights(best_rows(res), res)))
                views.append((path, summary_table(res) if all_families else terminal_view(best_rows(res), res, False)))
    if inputs.exit_code == 2:
        raise typer.Exit(2)
    if output is None and out_format == o.OutputFormat.table and not wide:
        view = with_source(views)
        if inputs.batch:
            view = view[["source"] + [c for c in view.columns if c != "source"]]
        else:
            view = view.drop(columns="source", errors="ignore")
        emit(view, out_format, None, flex=("status",),
             title=f"asymmetry inference{'' if inputs.batch else ': ' + str(files[0])} ({ci:.0%} intervals; "
                   f"{'every family' if all_families else 'best-supported family; --all-families for the rest'})")
    else:
        emit(with_source(frames), out_format, output, title="asymmetry inference", wide=wide,
             command="infer-asymmetry")
    raise typer.Exit(EXIT_PROBLEMS if (problems or inputs.failed) else EXIT_OK)


def _with_measured_asymmetry(res, tracks):
    """Beside the psi-based inference: the asymmetry measured on the centreline (columns measured_*)."""
    from ..beat.fit import measured_asymmetry

    try:
        meas = measured_asymmetry(tracks)
    except ValueError as exc:
        say(f"note: no asymmetry measured on the centreline ({exc})")
        return res
    for r in meas.itertuples(index=False):
        say(f"  {r.track_id}: measured on the centreline: kappa0 = {r.measured_kappa0:.3g} "
            f"[{r.measured_kappa0_lo:.3g}, {r.measured_kappa0_hi:.3g}] per flagellum length "
            f"({r.measured_length_um:.3g} um), alpha = {r.measured_alpha:.3g} (95 %)")
    # the head axis of a centreline import is derived from the flagellum (spermtrack.beat.frame, axis_fit): psi
    # within 2 deg of the truth on simulated cells whose beat is measured with status ok; the head is not in the data
    caveat = ("psi from a head axis derived from the flagellum (no rigid head in the data; within 2 deg on simulated "
              "cells with a clear beat); compare with the asymmetry measured on the centreline (measured_*)")
    res = res.copy()
    res["lut_status"] = [f"{st}; {caveat}" if isinstance(st, str) else caveat for st in res["lut_status"]]
    say(f"note: {caveat}")
    return res.merge(meas, on="track_id", how="left")
