"""``spermtrack build-lut``: a lookup table over a parameter grid (local workers or Dask)."""
from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path

import typer

from . import _options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, fail, say
from ._output import check_output


def _kv(items: list[str] | None, what: str) -> dict | None:
    if not items:
        return None
    out: dict[str, int | float | str] = {}
    for it in items:
        key, sep, val = it.partition("=")
        if not sep:
            raise fail(f"--{what} expects key=value, got {it!r}")
        try:
            out[key.strip()] = int(val) if val.strip().lstrip("-").isdigit() else float(val)
        except ValueError:
            out[key.strip()] = val
    return out


def _head_and_layout(preset: str | None, layout: str | None, head: dict | None, disc: dict | None,
                     length_um: float) -> tuple[dict | None, dict | None, float]:
    """``--head-preset`` / ``--layout`` merged under the explicit ``--head`` / ``--disc`` keys."""
    if preset:
        import sim

        h = sim.Head.preset(preset)
        head = {"a1": h.a1, "a2": h.a2, "a3": h.a3, "species": h.species, **(head or {})}
        if length_um == 45.0:  # the option's default: use the preset's flagellum for the CASA track
            length_um = sim.HEAD_PRESETS[sim.species_key(preset)]["flagellum_length_um"]
    if layout not in (None, "default"):
        import sim

        if layout not in ("nearest", "legacy"):
            raise ValueError(f"--layout {layout!r}: expected default, nearest or legacy")
        layout_disc = sim.Discretisation.nearest() if layout == "nearest" else sim.Discretisation.legacy()
        disc = {**layout_disc.params(), **(disc or {})}
    return head, disc, length_um


@app.command("build-lut")
def build_lut(
    model: str = typer.Option("xyz", "--model", help="Waveform model(s): xyz, kappa, or both as 'xyz,kappa'."),
    k: str = typer.Option("2pi", "--k", help="xyz-model wavenumber(s): pi, 2pi, 3pi or a number; several as 'pi,2pi,3pi'."),
    B: str = typer.Option("0:0.5:11", "--B", help="xyz asymmetry axis: start:stop:n[:log] or a list."),
    alpha: str = typer.Option("1e-3:1:25:log", "--alpha", help="xyz out-of-plane axis (log-spaced recommended)."),
    kappa0: str = typer.Option("0:0.6:11", "--kappa0", help="kappa-model curvature-bias axis (1/L)."),
    tau: str = typer.Option("1e-3:20:25:log", "--tau", help="kappa-model torsion axis (1/L)."),
    length_convention: str = typer.Option("arclength", "--length-convention", help="xyz-model cut: arclength or zeta."),
    output: Path = typer.Option(..., "-o", "--output", help="LUT Parquet file to write (the result table)."),
    workers: int = typer.Option(None, "--jobs", "-j", parser=o.COUNT, help="Local worker processes (default: all cores)."),
    workers_alias: o.WorkersAlias = None,
    scheduler: str = typer.Option(None, "--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 "
                                  "(default: $DASK_SCHEDULER_ADDRESS if set, else local workers)."),
    n_phases: int = typer.Option(None, "--n-phases", parser=o.COUNT, help="Phases per beat of the mobility solve (default: simulator's choice)."),
    disc: list[str] = typer.Option(None, "--disc", help="Discretisation option key=value (sim.Discretisation), repeatable."),
    head: list[str] = typer.Option(None, "--head", help="Head option key=value (sim.Head), repeatable."),
    head_preset: str = typer.Option(None, "--head-preset", help="Head preset human or sea_urchin (recorded in the "
                                    "LUT metadata; sets the CASA track's flagellum length unless --length-um is given)."),
    layout: str = typer.Option(None, "--layout", help="Discretisation layout: default, nearest or legacy "
                               "(combined with --disc key=value)."),
    length_um: float = typer.Option(45.0, "--length-um", parser=o.POSITIVE, help="Flagellum length of the CASA track [um]."),
    beat_hz: float = typer.Option(20.0, "--beat-frequency", parser=o.POSITIVE,
                                  help="Beat frequency of the CASA track [Hz]."),
    beat_hz_alias: o.BeatHzAlias = None,
    track_fps: float = typer.Option(200.0, "--track-fps", parser=o.POSITIVE, help="Sampling rate of the CASA track, frames/s."),
    track_s: float = typer.Option(4.0, "--track-s", parser=o.POSITIVE, help="Duration of the CASA track, s."),
    casa: bool = typer.Option(True, "--casa/--no-casa", help="Add 3D/2D CASA columns (when spermtrack.casa is installed)."),
    resume: bool = typer.Option(True, "--resume/--no-resume", help="Resume an interrupted build from its journal."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar with ETA on stderr."),
    point_function: str = typer.Option(None, "--point-function", hidden=True, help="module:function (testing)."),
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Summary output: table, csv or json."),
) -> None:
    """Simulate a parameter grid into a lookup table.

    Every grid point is simulated; the table is Parquet with provenance and a content hash.

    Example: spermtrack build-lut --model xyz --k 2pi --B 0:0.5:11 --alpha 1e-3:1:25:log -o lut.parquet
    """
    from ..lut import Grid, build, parse_axis, parse_k
    from ..lut.build import DEFAULT_POINT_FUNCTION
    from ..lut.store import LUTError

    try:
        grids = []
        models = [m.strip() for m in model.split(",") if m.strip()]
        for m in models:
            if m == "xyz":
                for kk in k.split(","):
                    grids.append(Grid("xyz", k=parse_k(kk), B=parse_axis(B), alpha=parse_axis(alpha),
                                      length_convention=length_convention))
            elif m == "kappa":
                grids.append(Grid("kappa", kappa0=parse_axis(kappa0), tau=parse_axis(tau)))
            else:
                raise ValueError(f"--model must be xyz, kappa or 'xyz,kappa', got {m!r}")
        import numpy as np

        for g in grids:  # every axis value and the wavenumber must be finite numbers
            for name, value in vars(g).items():
                arr = np.asarray(value) if isinstance(value, (int, float, np.ndarray, list, tuple)) else None
                if arr is not None and arr.dtype.kind == "f" and not np.isfinite(arr).all():
                    raise ValueError(f"--{name}: values must be finite, got {value}")
    except ValueError as exc:
        raise fail(str(exc))
    workers = o.either(workers, workers_alias, "--jobs", "--workers")
    beat_hz = o.either(beat_hz, beat_hz_alias, "--beat-frequency", "--beat-hz")
    check_output(output, (), (".parquet", ".pq"))
    scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or ""
    try:
        head_kw, disc_kw, length_um = _head_and_layout(head_preset, layout, _kv(head, "head"), _kv(disc, "disc"),
                                                       length_um)
    except ValueError as exc:
        raise fail(str(exc))
    settings = {"n_phases": n_phases, "discretisation": disc_kw, "head": head_kw,
                "casa": None if casa else False,
                "track": {"flagellum_length_um": length_um, "beat_frequency_hz": beat_hz, "fps": track_fps,
                          "duration_s": track_s}}
    n = sum(len(g) for g in grids)
    where = f"Dask scheduler {scheduler}" if scheduler else f"{workers or os.cpu_count()} local workers"
    say(f"building {n} points ({', '.join(g.family for g in grids)}) on {where} -> {output}")
    command = "spermtrack " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv else None
    try:
        table = build(grids, output=output, workers=workers, scheduler=scheduler or None, settings=settings,
                      point_function=point_function or DEFAULT_POINT_FUNCTION, resume=resume, progress=progress,
                      command=command)
    except (LUTError, ImportError, OSError) as exc:
        raise fail(str(exc))
    if table is None:
        raise fail("no table was built")
    d = table.data
    summary = (d.assign(failed=d["status"] != "ok").groupby("family", sort=False)
               .agg(points=("status", "size"), failed=("failed", "sum"), mean_s=("elapsed_s", "mean")).reset_index())
    emit(summary, out_format, None, title=f"LUT {output}")
    for _, r in d[d["status"] != "ok"].iterrows():
        say(f"failed point {r['family']} {r['asymmetry']:.4g}, {r['out_of_plane']:.4g}: {r['error']}")
    raise typer.Exit(EXIT_PROBLEMS if (d["status"] != "ok").any() else EXIT_OK)
