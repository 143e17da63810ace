"""Regenerate every atlas figure into one folder.

    python examples/make_figures.py OUTDIR                 # bundled LUT, or a small one built here
    python examples/make_figures.py OUTDIR --lut my.parquet
    python examples/make_figures.py OUTDIR --small          # force the small LUT (~1 min on 2 cores)

Writes, per model family of the lookup table (``xyz-kpi``, ``xyz-k2pi``, ``xyz-k3pi``, ``kappa``):

* ``psi_vs_alpha_FAMILY.png``       psi1..3 against alpha for several B (the paper's Fig. 3 H-J analogue)
* ``progressive_speed_FAMILY.png``  progressive speed over (alpha, B)
* ``dT_rot_FAMILY.png``             orientation-orbit period against alpha
* ``casa_deviation_FAMILY.png``     (2D - 3D)/3D of each CASA parameter over (alpha, B)
* ``mode_map_FAMILY.png``           path mode over (alpha, B) (when modes are available, below)

plus ``casa_deviation_rolls_{mean,worst}.png`` (CASA deviation averaged over / worst over viewing
rolls, from ``examples/casa_deviation_maps.py`` when present), an example swimmer as
``example_swimmer.mp4`` (lab and body frames) and ``example_swimmer.rrd`` (rerun), and
``figures.csv`` listing every output with its status and time.

The LUT is ``--lut PATH``, else the bundled default (``spermtrack.lut.load()``), else a small
LUT built here with the simulator (xyz-model k = 2 pi, 5 B x 7 alpha, and the kappa-model,
4 kappa0 x 5 tau; written to ``OUTDIR/small_lut.parquet`` and reused on the next run).
Path modes come from a ``mode`` column of the LUT, else from the classifier's mode definition
(``spermtrack.classify.rule_mode`` on ``path_features``) applied to noise-free simulated tracks of
up to 5 x 7 points per family (cached in ``OUTDIR/mode_grid.csv``).
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

from spermtrack.viz import figures  # noqa: E402

SMALL_XYZ = dict(B=np.linspace(0.0, 0.5, 5), alpha=np.geomspace(1e-3, 1.0, 7))
SMALL_KAPPA = dict(kappa0=np.linspace(0.0, 0.6, 4), tau=np.geomspace(1e-3, 20.0, 5))


def small_lut(path: Path, workers: int):
    """Build (or reuse) the small LUT of this script."""
    from spermtrack import lut

    if path.exists():
        try:
            return lut.load(path)
        except Exception as exc:  # stale or broken: rebuild
            print(f"rebuilding {path}: {exc}", file=sys.stderr)
    grids = [lut.Grid(model="xyz", k=2 * np.pi, **SMALL_XYZ), lut.Grid(model="kappa", **SMALL_KAPPA)]
    return lut.build(grids, output=path, workers=workers, command="python examples/make_figures.py")


def get_lut(args, outdir: Path):
    from spermtrack import lut

    if args.lut:
        return lut.load(args.lut), str(args.lut)
    if not args.small:
        try:
            table = lut.load()
            return table, f"bundled ({lut.default_lut_path()})"
        except (FileNotFoundError, lut.LUTError) as exc:
            print(f"no bundled LUT ({exc}); building a small one", file=sys.stderr)
    path = outdir / "small_lut.parquet"
    return small_lut(path, args.workers), f"small, built here ({path})"


def _classify_point(args) -> dict:
    """Simulate one grid point, sample a noise-free dimensional track, label its path mode.

    The label is the written definition of the modes (``spermtrack.classify.rule_mode`` on
    ``path_features``): on noise-free simulated tracks that is the reference the trained
    classifier learns from, and it needs no training table.
    """
    family, model, k, asym, oop = args
    from threadpoolctl import threadpool_limits

    import sim
    from spermtrack import Tracks
    from spermtrack.classify import path_features, rule_mode

    wf = sim.XYZWaveform(k=k, B=asym, alpha=oop) if model == "xyz" else sim.KappaWaveform(kappa0=asym, tau=oop)
    with threadpool_limits(1):
        res = sim.simulate(wf)
    df, meta = res.track_table(beats=30, samples_per_beat=25, length_um=45.0, beat_hz=20.0)
    feats = path_features(Tracks(df, meta))
    return {"family": family, "model": model, "asymmetry": asym, "out_of_plane": oop,
            "mode": str(rule_mode(feats).iloc[0]), "mode_status": feats["feature_status"].iloc[0]}


def mode_table(table, outdir: Path, workers: int) -> tuple[pd.DataFrame | None, str]:
    """Path modes over the grid: the LUT's ``mode`` column, else the classifier on the small grid."""
    d = figures.lut_frame(table)
    if "mode" in d.columns:
        return d, "LUT column 'mode'"
    if importlib.util.find_spec("spermtrack.classify") is None:
        return None, "no mode column in the LUT and spermtrack.classify is not available"
    cache = outdir / "mode_grid.csv"
    if cache.exists():
        return pd.read_csv(cache), f"cached {cache}"
    jobs = []
    for fam, g in d.groupby("family"):
        model, k = g["model"].iloc[0], float(g["k"].iloc[0])
        a = figures._pick(g["asymmetry"].to_numpy(), 5)
        o = figures._pick(g["out_of_plane"].to_numpy(), 7)
        jobs += [(fam, model, k, float(x), float(y)) for x in a for y in o]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max(1, workers)) as pool:
        rows = list(pool.map(_classify_point, jobs))
    modes = pd.DataFrame(rows)
    modes.to_csv(cache, index=False)
    return modes, f"spermtrack.classify rules on {len(jobs)} simulated tracks (30 beats, 500 fps)"


def casa_rolls(outdir: Path, workers: int) -> list[dict]:
    """The CASA engineer's viewing-roll deviation maps (examples/casa_deviation_maps.py), if present."""
    script = ROOT / "examples" / "casa_deviation_maps.py"
    if not script.exists():
        return [{"figure": "casa_deviation_rolls", "family": "xyz-k2pi", "path": "",
                 "status": "examples/casa_deviation_maps.py not present"}]
    import subprocess

    prefix = outdir / "casa_deviation_rolls"
    # its own process: the script's worker pool imports its functions by module name
    res = subprocess.run([sys.executable, str(script), "--out", str(prefix), "--workers", str(workers)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        tail = (res.stderr or res.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"examples/casa_deviation_maps.py exited {res.returncode}: {tail[0]}")
    return [{"figure": f"casa_deviation_rolls_{w}", "family": "xyz-k2pi", "path": str(prefix) + f"_{w}.png",
             "status": "ok"} for w in ("mean", "worst")]


def example_swimmer(outdir: Path) -> list[dict]:
    """One simulated swimmer (xyz, k = 2 pi, B = 0.2, alpha = 0.5) as an MP4 and a rerun recording."""
    import sim
    from spermtrack import Tracks
    from spermtrack.viz import log_simulation, movie_from_simulation

    res = sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.5))
    df, meta = res.track_table(beats=4, samples_per_beat=30, length_um=45.0, beat_hz=20.0)
    tracks = Tracks(df, meta)
    movie_from_simulation(res, outdir / "example_swimmer.mp4", tracks, fps=30)
    log_simulation(res, outdir / "example_swimmer.rrd", tracks)
    return [{"figure": "example_swimmer", "family": "xyz-k2pi", "path": str(outdir / f"example_swimmer.{e}"),
             "status": "ok"} for e in ("mp4", "rrd")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir", type=Path, help="folder for the figures (created)")
    ap.add_argument("--lut", type=Path, help="LUT Parquet file (default: bundled, else a small one built here)")
    ap.add_argument("--small", action="store_true", help="use the small LUT built here even if a bundled one exists")
    ap.add_argument("--workers", type=int, default=2, help="processes for simulations (default 2)")
    ap.add_argument("--no-modes", action="store_true", help="skip the mode map")
    ap.add_argument("--no-casa-rolls", action="store_true", help="skip the viewing-roll CASA maps")
    ap.add_argument("--no-swimmer", action="store_true", help="skip the example movie and recording")
    ap.add_argument("--dpi", type=int, default=150)
    args = ap.parse_args(argv)
    out = args.outdir
    out.mkdir(parents=True, exist_ok=True)
    log = []

    def step(name, fn):
        t0 = time.perf_counter()
        try:
            rows = fn()
        except Exception as exc:  # one failing step never stops the others
            rows = [{"figure": name, "family": "", "path": "", "status": f"{type(exc).__name__}: {exc}"}]
        dt = time.perf_counter() - t0
        for r in rows:
            r.setdefault("seconds", round(dt / max(1, len(rows)), 2))
        log.extend(rows)
        print(f"{name}: {dt:.1f} s", file=sys.stderr)

    t0 = time.perf_counter()
    table, source = get_lut(args, out)
    print(f"LUT: {source}: {table!r} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    modes = None
    if not args.no_modes:
        t0 = time.perf_counter()
        try:
            modes, msource = mode_table(table, out, args.workers)
        except Exception as exc:
            modes, msource = None, f"{type(exc).__name__}: {exc}"
        print(f"modes: {msource} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
        if modes is None:
            log.append({"figure": "mode_map", "family": "", "path": "", "status": msource})
    step("atlas", lambda: figures.save_atlas(table, out, modes=modes, dpi=args.dpi).to_dict("records"))
    if not args.no_casa_rolls:
        step("casa_deviation_rolls", lambda: casa_rolls(out, args.workers))
    if not args.no_swimmer:
        step("example_swimmer", lambda: example_swimmer(out))
    report = pd.DataFrame(log)
    report.to_csv(out / "figures.csv", index=False)
    print(report.to_string(index=False))
    return 0 if (report["status"] == "ok").all() else 1


if __name__ == "__main__":
    raise SystemExit(main())
