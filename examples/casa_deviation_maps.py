"""Deviation maps: how much 2D CASA misstates 3D CASA over the xyz-model's (B, alpha) grid.

For each waveform (xyz-model, k = 2 pi, asymmetry B, out-of-plane amplitude alpha) the script
simulates one swimmer (``sim.simulate``), samples a track of ``--duration-s`` seconds at ``--fps``
frames per second, dimensionalised with a flagellum length (``--flagellum-um``, default 45 µm, the
length the simulator's head is scaled to) and a beat frequency (``--beat-hz``, default 20 Hz), and
computes CASA in 3D and on 2D projections (``spermtrack.casa.casa``, window one beat period).

Viewing geometry. A microscope sees a cell swimming in its focal plane, in any roll about its
swimming direction. The track is turned (:func:`viewing_frame`) so that the swimming direction
is lab x -- the central (screw) axis of a rotating swimmer that advances along it, the longest
principal axis of a non-rotating one -- and the main direction of the beat-scale wiggle is y (a
swimmer that mostly circles over the track gets its circle in xy instead). The 2D views look
along directions perpendicular to x at roll angles 0, 180/n, ... degrees (roll 0 looks along z:
the wiggle plane -- the beat plane of a planar beat -- in focus). The maps show the
relative deviation (2D - 3D)/3D averaged over the rolls and its worst case over the rolls.

Outputs (``--out PREFIX``, default ``casa_deviation``): ``PREFIX_mean.png`` and
``PREFIX_worst.png`` (one panel per parameter), ``PREFIX.csv`` (every grid point and roll), and
the largest deviations printed on stdout.

    python examples/casa_deviation_maps.py                 # 6 x 5 grid, ~1 min on 2 cores
    python examples/casa_deviation_maps.py --fine --workers 2   # 11 x 13 grid
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import sim
from spermtrack import Tracks
from spermtrack.casa import PARAMETERS, casa
from spermtrack.casa.geometry import centred_average


def _transverse(vectors: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Unit principal direction of ``vectors`` perpendicular to the unit vector ``a``."""
    across = vectors - np.outer(vectors @ a, a)
    u = np.linalg.svd(across, full_matrices=False)[2][0]
    u = u - (u @ a) * a
    return u / np.linalg.norm(u)


def viewing_frame(positions: np.ndarray, axis: np.ndarray | None, frames_per_beat: int) -> Rotation:
    """Rotation that puts the swimming direction along lab x and the wiggle plane in xy.

    The swimming direction is the central (screw) ``axis`` of a rotating swimmer, or the longest
    principal axis of the positions of a non-rotating one (``axis`` None); y is the main direction
    of the beat-scale wiggle (offset from the one-beat moving average) across it. A rotating
    swimmer that spreads across its axis more than it advances along it over the track (it mostly
    circles) goes axis -> z instead: its circle in focus, as for a cell circling in the focal plane.
    """
    c = positions - positions.mean(axis=0)
    avg, offset = centred_average(positions, frames_per_beat)
    wiggle = positions[offset:offset + len(avg)] - avg
    if axis is None:
        a = np.linalg.svd(c, full_matrices=False)[2][0]
    else:
        a = np.asarray(axis, float) / np.linalg.norm(axis)
    u = _transverse(wiggle, a)
    rows = np.vstack([a, u, np.cross(a, u)])  # x: swimming direction, y: wiggle
    if axis is not None:
        along, across = np.ptp(c @ a), np.ptp(c @ _transverse(c, a))
        if along < across:  # circles about its axis
            v = _transverse(c, a)
            rows = np.vstack([v, np.cross(a, v), a])
    return Rotation.from_matrix(rows)


def view_axes(n_rolls: int) -> list[tuple[float, np.ndarray]]:
    """Viewing directions perpendicular to lab x, at rolls 0, 180/n, ... degrees (0: along z)."""
    rolls = np.arange(n_rolls) * 180.0 / n_rolls
    return [(float(r), np.array([0.0, -np.sin(np.radians(r)), np.cos(np.radians(r))])) for r in rolls]


def one_point(args) -> list[dict]:
    """Simulate one (B, alpha) and return one row per viewing roll."""
    B, alpha, opts = args
    with threadpool_limits(1):
        res = sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=B, alpha=alpha))
    table = dict(fps=opts["fps"], duration_s=opts["duration_s"], length_um=opts["flagellum_um"],
                 beat_hz=opts["beat_hz"])
    df, meta = res.track_table(**table)
    axis = res.exact.get("precession_axis") if res.exact.get("rotates") else None
    R0 = viewing_frame(df[["x", "y", "z"]].to_numpy(), axis, int(round(opts["fps"] / opts["beat_hz"])))
    df, meta = res.track_table(**table, R0=R0)
    tracks = Tracks(df, meta)
    rows = []
    for roll, axis in view_axes(opts["rolls"]):
        out = casa(tracks, view_axis=axis).iloc[0].to_dict()
        rows.append({"B": B, "alpha": alpha, "roll_deg": roll, **out})
    return rows


def run_grid(B_values, alpha_values, opts, workers: int = 1) -> pd.DataFrame:
    jobs = [(float(B), float(a), opts) for B in B_values for a in alpha_values]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            results = list(pool.map(one_point, jobs))
    else:
        results = [one_point(j) for j in jobs]
    return pd.DataFrame([row for rows in results for row in rows])


def summarise(results: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per grid point: deviation averaged over rolls, and the roll-wise worst (largest |dev|)."""
    dev = [f"{p}_dev" for p in PARAMETERS]
    grouped = results.groupby(["B", "alpha"])[dev]
    mean = grouped.mean().reset_index()
    worst = grouped.agg(lambda s: s.loc[s.abs().idxmax()] if s.notna().any() else np.nan).reset_index()
    return mean, worst


def _edges(centres: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around grid centres (geometric midpoints on a log axis)."""
    c = np.log10(centres) if log else np.asarray(centres, float)
    if len(c) == 1:
        e = np.array([c[0] - 0.5, c[0] + 0.5])
    else:
        mid = 0.5 * (c[1:] + c[:-1])
        e = np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])
    return 10**e if log else e


def plot_maps(summary: pd.DataFrame, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    B = np.sort(summary["B"].unique())
    alpha = np.sort(summary["alpha"].unique())
    fig, axes = plt.subplots(3, 3, figsize=(12, 10), constrained_layout=True)
    for ax, p in zip(axes.flat, PARAMETERS):
        grid = summary.pivot(index="B", columns="alpha", values=f"{p}_dev").reindex(index=B, columns=alpha)
        z = 100 * grid.to_numpy(float)
        lim = np.nanmax(np.abs(z)) if np.isfinite(z).any() else 1.0
        mesh = ax.pcolormesh(_edges(alpha, True), _edges(B, False), z, cmap="RdBu_r", vmin=-lim, vmax=lim)
        ax.set_xscale("log")
        ax.set_title(p)
        ax.set_xlabel("out-of-plane amplitude α")
        ax.set_ylabel("asymmetry B")
        fig.colorbar(mesh, ax=ax, label="(2D − 3D)/3D  [%]")
    fig.suptitle(title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    """Run the grid, write the figures and the CSV, print the largest deviations."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-B", type=int, default=6, help="B values in [0, 0.5] (default 6)")
    ap.add_argument("--n-alpha", type=int, default=5, help="alpha values log-spaced in [1e-3, 1] (default 5)")
    ap.add_argument("--fine", action="store_true", help="11 x 13 grid (a few minutes with --workers 2)")
    ap.add_argument("--flagellum-um", type=float, default=45.0, help="flagellum length, µm (default 45)")
    ap.add_argument("--beat-hz", type=float, default=20.0, help="beat frequency, Hz (default 20)")
    ap.add_argument("--fps", type=float, default=500.0, help="frame rate, 1/s (default 500: 25 frames per beat)")
    ap.add_argument("--duration-s", type=float, default=1.0, help="track duration, s (default 1)")
    ap.add_argument("--rolls", type=int, default=4, help="viewing rolls about the swimming direction (default 4)")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--out", default="casa_deviation", help="output prefix (default casa_deviation)")
    args = ap.parse_args(argv)
    n_B, n_alpha = (11, 13) if args.fine else (args.n_B, args.n_alpha)
    B_values = np.linspace(0.0, 0.5, n_B)
    alpha_values = np.geomspace(1e-3, 1.0, n_alpha)
    opts = dict(fps=args.fps, duration_s=args.duration_s, flagellum_um=args.flagellum_um,
                beat_hz=args.beat_hz, rolls=args.rolls)
    t0 = time.perf_counter()
    results = run_grid(B_values, alpha_values, opts, args.workers)
    elapsed = time.perf_counter() - t0
    mean, worst = summarise(results)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    results.to_csv(out.with_name(out.name + ".csv"), index=False)
    setup = (f"xyz-model k = 2π, L = {args.flagellum_um:g} µm, f = {args.beat_hz:g} Hz, "
             f"{args.fps:g} fps, {args.duration_s:g} s, window one beat")
    plot_maps(mean, f"2D vs 3D CASA, mean over {args.rolls} viewing rolls — {setup}", out.with_name(out.name + "_mean.png"))
    plot_maps(worst, f"2D vs 3D CASA, worst viewing roll — {setup}", out.with_name(out.name + "_worst.png"))
    bad = results[results["casa_status"] != "ok"]
    print(f"{len(B_values)} x {len(alpha_values)} grid, {args.rolls} rolls, {elapsed:.0f} s; {setup}")
    if len(bad):
        print(f"{len(bad)} rows with a status other than ok, e.g.: {bad['casa_status'].iloc[0]}")
    face_on = results[results["roll_deg"] == 0].reset_index(drop=True)
    print(f"{'parameter':<10} {'max |mean dev| %':>17} {'at B, alpha':>16} {'max |dev| %':>12} "
          f"{'at B, alpha, roll':>22} {'roll 0: max |dev| %':>20} {'at B, alpha':>14}")
    for p in PARAMETERS:
        c = f"{p}_dev"
        if not results[c].notna().any():
            print(f"{p:<10} {'n/a':>17}")
            continue
        i = mean[c].abs().idxmax()
        j = results[c].abs().idxmax()
        k = face_on[c].abs().idxmax()
        roll = f"{results.roll_deg[j]:g}°"
        print(f"{p:<10} {100 * mean[c].iloc[i]:>17.1f} {mean.B[i]:>7.2f}, {mean.alpha[i]:<8.3g}"
              f"{100 * results[c].iloc[j]:>12.1f} {results.B[j]:>8.2f}, {results.alpha[j]:<7.3g}, {roll:<5}"
              f"{100 * face_on[c].iloc[k]:>18.1f} {face_on.B[k]:>9.2f}, {face_on.alpha[k]:.3g}")
    print(f"figures: {out.with_name(out.name + '_mean.png')}, {out.with_name(out.name + '_worst.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
