"""Simulator benchmark: ``python -m sim.bench [--json] [--repeats N] [--direct-beats B] [--convergence]``.

At the default resolution (136 force / 700 quadrature points, M = DEFAULT_N_PHASES)
for the xyz-model (k = 2 pi, B = 0.2, alpha = 0.5) it reports

* ``solve_ms``: one mobility solve (``MobilitySolver.solve``: assembly, Schur complement, forces),
  median (``_best``: fastest);
* ``beat_s``: the M solves of one beat (``MobilitySolver.velocities``: the geometry of all phases
  in one evaluation, then assembly and solve phase by phase); ``beat_solve_cpu_ms``: its CPU
  time per solve, the per-solve cost inside a point;
* ``point_s``: one full parameter point -- solver set-up, M solves, one-beat integration, screw
  decomposition and exact observables (what a lookup-table point costs), median and best;
* ``one_beat_1000_beats_s``: a full point plus a 1000-beat trajectory at 50 samples per beat;
  ``direct_1000_beats_s``: the ``direct`` method (a solve in every integrator step) run for a few
  beats and extrapolated to 1000;
* ``lut_point_s``: a lookup-table point (``spermtrack.lut.point.simulate_point``: the point plus
  its CASA track); ``floor_point_s``: M dense LU factorisations of the full system (what the
  solves alone would cost without the Schur complement); ``*_cpu_*``: CPU time of this process
  (meaningful on a shared machine; ``*_best``: the fastest run); ``lut_point_kappa_*``: the
  same for the kappa-model point (kappa0 = 0.3, tau = 0.5); ``default_lut_2cores_s``: 1,100
  xyz LUT points on 2 cores, ``default_lut_2cores_mix_s``: the default table's mix (three xyz
  families, one kappa);
  ``non_solve_point_cpu_s``: the CPU time of a point less that of its beat (set-up,
  integration, observables);
* ``before``: the same figures measured for spermtrack 8ba8d59 (before the fast path) on the
  development machine (recorded, not measured by this run);
* ``--convergence``: the discretisation study of :func:`sim.convergence.convergence_study`;
* ``lu_gflops``: achieved rate of the dense factorisation of the mobility system (one BLAS
  thread, as the solver runs), against ``peak_gflops_1thread`` / ``peak_gflops_all``: numpy's own
  rate on a large matrix product (2 n^3 flops) with one thread and with all threads.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import scipy.linalg as la
from threadpoolctl import threadpool_info, threadpool_limits

from . import MobilitySolver, XYZWaveform
from .simulate import DEFAULT_N_PHASES, simulate

TWO_PI = 2 * np.pi


_BEST: dict = {}

#: Figures of spermtrack 8ba8d59 (per-phase assembly with reduceat, DOP853 one-beat integration),
#: measured with this script's measurements on the development machine (docs/performance.md).
BEFORE = {"commit": "8ba8d59", "solve_cpu_ms": 6.71, "beat_cpu_s": 0.123, "point_cpu_s": 0.178,
          "lut_point_cpu_s": 0.183, "lut_point_kappa_cpu_s": 0.155, "floor_point_cpu_s": 0.051,
          "default_lut_2cores_s": 101.0,
          "measured": "2026-12-21, 2 shared cores at load average 11, medians of 3 runs alternating "
                      "with the current code (its figures under the same load: solve 2.9-4.3 ms, "
                      "beat 0.076-0.107 s, LUT point 0.087-0.126 s)"}


_CPU: dict = {}
_BEST_CPU: dict = {}


def _median_time(fn, repeats: int, name: str | None = None) -> float:
    """Median wall time of ``repeats`` calls; the best is kept in ``_BEST[name]`` and the
    median CPU time of this process in ``_CPU[name]``."""
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    if name:
        _BEST[name] = min(times)
        _CPU[name] = statistics.median(cpu)
        _BEST_CPU[name] = min(cpu)
    return statistics.median(times)


def _matmul_gflops(n: int = 2000, threads: int | None = None) -> float:
    a = np.random.default_rng(0).standard_normal((n, n))
    b = np.random.default_rng(1).standard_normal((n, n))
    with threadpool_limits(threads):
        a @ b  # warm up
        dt = _median_time(lambda: a @ b, 3)
    return 2 * n ** 3 / dt / 1e9


def run(repeats: int = 5, direct_beats: int = 2) -> dict:
    """Run the benchmark; returns a JSON-able dict (times in s unless named _ms)."""
    from .allocator import keep_freed_memory

    allocator = keep_freed_memory()  # as a LUT worker runs (spermtrack.lut.point.simulate_point)
    wf = XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5)
    solver = MobilitySolver(wf)
    M = DEFAULT_N_PHASES
    phases = TWO_PI * np.arange(M) / M
    solver.solve(0.1)  # warm up
    solve_s = _median_time(lambda: solver.solve(0.37), max(20, 4 * repeats), "solve")
    beat_s = _median_time(lambda: solver.velocities(phases), max(3, repeats), "beat")
    setup_s = _median_time(lambda: MobilitySolver(wf), repeats)
    point_s = _median_time(lambda: simulate(XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5)), repeats, "point")

    def thousand():
        s = simulate(XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5), solver=solver)
        s.trajectory(TWO_PI * np.arange(1000 * 50 + 1) / 50)

    one_1000 = _median_time(thousand, max(1, repeats // 2))
    t0 = time.perf_counter()
    direct = simulate(wf, solver=solver, method="direct", direct_beats=direct_beats)
    direct_s = time.perf_counter() - t0

    A, b = solver.system(0.37)  # the dense system of one solve
    n = A.shape[0]
    with threadpool_limits(1):
        lu_s = _median_time(lambda: la.lu_factor(A, check_finite=False), max(50, 10 * repeats), "lu")
    # a LUT point: simulate + the CASA track (spermtrack.lut.point, when spermtrack is installed)
    try:
        from spermtrack.lut.build import DEFAULT_TRACK
        from spermtrack.lut.point import simulate_point

        task = {"model": "xyz", "k": TWO_PI, "asymmetry": 0.2, "out_of_plane": 0.5,
                "length_convention": "arclength"}
        kappa = {"model": "kappa", "k": TWO_PI, "asymmetry": 0.3, "out_of_plane": 0.5}
        lut_settings = {"casa": True, "track": dict(DEFAULT_TRACK), "n_phases": M}
        simulate_point(task, lut_settings)
        simulate_point(kappa, lut_settings)
        lut_point_s = _median_time(lambda: simulate_point(task, lut_settings), max(9, 2 * repeats), "lut_point")
        lut_kappa_s = _median_time(lambda: simulate_point(kappa, lut_settings), max(9, 2 * repeats),
                                   "lut_point_kappa")
    except ImportError:  # sim installed alone
        lut_point_s = lut_kappa_s = float("nan")
        for name in ("lut_point", "lut_point_kappa"):
            _CPU[name] = _BEST[name] = _BEST_CPU[name] = float("nan")
    return {
        "waveform": repr(wf),
        "n_unknowns": int(n),
        "n_phases": M,
        "solve_ms": 1e3 * solve_s,
        "solve_ms_best": 1e3 * _BEST["solve"],
        "solve_cpu_ms": 1e3 * _CPU["solve"],
        "beat_s": beat_s,
        "beat_cpu_s": _CPU["beat"],
        "beat_solve_cpu_ms": 1e3 * _CPU["beat"] / M,
        "solver_setup_s": setup_s,
        "point_s": point_s,
        "point_s_best": _BEST["point"],
        "point_cpu_s": _CPU["point"],
        "non_solve_point_cpu_s": _CPU["point"] - _CPU["beat"],
        "lut_point_s": lut_point_s,
        "lut_point_cpu_s": _CPU["lut_point"],
        "lut_point_cpu_s_best": _BEST_CPU["lut_point"],
        "lut_point_kappa_s": lut_kappa_s,
        "lut_point_kappa_cpu_s": _CPU["lut_point_kappa"],
        "lut_point_kappa_cpu_s_best": _BEST_CPU["lut_point_kappa"],
        # the floor: what the M solves of a point would cost as dense LU factorisations alone
        "floor_point_s": lu_s * M,
        "floor_point_cpu_s": _CPU["lu"] * M,
        # the 1,100-point default LUT on 2 cores from the CPU time of one LUT point
        "default_lut_2cores_s": 1100 * _CPU["lut_point"] / 2,
        # the default table's families: three xyz-model (k = pi, 2pi, 3pi) and the kappa-model
        "default_lut_2cores_mix_s": 1100 * (3 * _CPU["lut_point"] + _CPU["lut_point_kappa"]) / 4 / 2,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "one_beat_1000_beats_s": one_1000,
        "direct_beats_run": direct_beats,
        "direct_solves": int(direct.motion.n_fun_evals),
        "direct_run_s": direct_s,
        "direct_1000_beats_s": direct_s * 1000 / direct_beats,
        "lu_ms": 1e3 * lu_s,
        "lu_gflops": (2 / 3) * n ** 3 / lu_s / 1e9,
        "lu_fraction_of_solve": lu_s / solve_s,
        "peak_gflops_1thread": _matmul_gflops(threads=1),
        "peak_gflops_all": _matmul_gflops(threads=None),
        "cpu_count": os.cpu_count(),
        "allocator_keeps_freed_memory": allocator,
        "blas": [{k: d.get(k) for k in ("internal_api", "version", "num_threads")} for d in threadpool_info()],
        "before": dict(BEFORE),
        "note": "wall-clock on this machine; on a shared machine figures are inflated by contention "
                "(the *_cpu_* figures are this process's CPU time)",
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim.bench", description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--repeats", type=int, default=5, help="repetitions per timing (median)")
    p.add_argument("--direct-beats", type=int, default=2, help="beats of the direct reference run")
    p.add_argument("--convergence", action="store_true",
                   help="print the convergence study (sim.convergence) of the benchmark waveform instead")
    args = p.parse_args(argv)
    if args.convergence:
        from .convergence import convergence_study, format_study

        study = convergence_study(XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5))
        if args.json:
            print(json.dumps([{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()
                               if k not in ("U", "Omega")} for r in study], indent=1))
        else:
            print(format_study(study))
        return 0
    res = run(args.repeats, args.direct_beats)
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    rows = [
        ("mobility solve", f"{res['solve_ms']:.2f} ms median, {res['solve_ms_best']:.2f} ms best "
                           f"({res['n_unknowns']} unknowns; LU {res['lu_ms']:.2f} ms)"),
        ("one beat (M solves)", f"{res['beat_s']:.3f} s (M = {res['n_phases']}; "
                                f"{res['beat_solve_cpu_ms']:.2f} ms CPU per solve)"),
        ("solver set-up", f"{res['solver_setup_s']:.3f} s"),
        ("full parameter point", f"{res['point_s']:.3f} s median, {res['point_s_best']:.3f} s best, "
                                 f"{res['point_cpu_s']:.3f} s CPU"),
        ("LUT point (+ CASA)", f"{res['lut_point_s']:.3f} s, {res['lut_point_cpu_s']:.3f} s CPU "
                               f"(kappa-model {res['lut_point_kappa_cpu_s']:.3f} s); floor "
                               f"(M LU factorisations) {res['floor_point_cpu_s']:.3f} s CPU"),
        ("default LUT, 2 cores", f"{res['default_lut_2cores_mix_s']:.0f} s (1,100 points, 3 xyz : 1 kappa, "
                                 "from the CPU time)"),
        ("1000 beats, one-beat", f"{res['one_beat_1000_beats_s']:.3f} s (incl. 50k-sample trajectory)"),
        ("1000 beats, direct", f"{res['direct_1000_beats_s']:.1f} s (extrapolated from "
                               f"{res['direct_beats_run']} beats, {res['direct_solves']} solves)"),
        ("dense LU rate", f"{res['lu_gflops']:.2f} GFLOP/s (1 thread)"),
        ("numpy matmul peak", f"{res['peak_gflops_1thread']:.2f} GFLOP/s 1 thread, "
                              f"{res['peak_gflops_all']:.2f} all threads ({res['cpu_count']} CPUs)"),
    ]
    w = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name:<{w}}  {value}")
    print(res["note"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
