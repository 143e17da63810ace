"""Benchmark (slow): short tracks through every analysis in time proportional to rows.

Run: ``python -m pytest -q -m slow tests/test_scale_bench.py -s``. For each of ``casa``,
``classify``, ``estimate`` (observables), ``infer`` (asymmetry from the observables) and
``analyze``, 10², 10³ and 10⁴ tracks of 20 rows each (the population of
``tests/test_observables_bench.py``: noisy, rotated copies of one swimmer with orientation) are
timed in one process, and the CPU time per row is printed. The time must be a fixed cost per
call (a few milliseconds: building the result tables), at most 25 ms, plus a cost per row that
is the same within 30 % from 10² to 10³ and from 10³ to 10⁴ tracks (the marginal cost per row).
At 10² tracks (2,000 rows) the fixed cost is a visible part of the time per row. The one-time loads (the bundled
classifier and lookup table) happen before the timing. CPU time, best of a few repeats, because
on a shared machine wall time measures the neighbours.
"""
import time

import pytest

from spermtrack import lut
from spermtrack.analysis import analyze
from spermtrack.casa import casa
from spermtrack.classify import classify, default_classifier
from spermtrack.observables import estimate

from test_observables_bench import make_population

SIZES = (100, 1_000, 10_000)
ROWS = 20
#: Largest allowed spread of the marginal time per row over the sizes (issue 16: 30 %).
SPREAD = 1.30
#: Largest fixed cost per call (CPU seconds): what 10² tracks take beyond 2,000 rows at the
#: marginal per-row cost (a few tables built whatever the size).
FIXED_COST_S = 0.025


def _cpu_per_row(fn, rows: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best / rows


@pytest.mark.slow
@pytest.mark.parametrize("command", ["casa", "classify", "estimate", "infer", "analyze"])
def test_time_per_row_is_constant_from_100_to_10000_short_tracks(command):
    default_classifier()
    table = lut.load()
    per_row = {}
    for n in SIZES:
        tracks = make_population(n, n_frames=ROWS)
        obs = estimate(tracks) if command == "infer" else None
        fn = {"casa": lambda: casa(tracks), "classify": lambda: classify(tracks),
              "estimate": lambda: estimate(tracks), "infer": lambda: lut.infer(obs, table),
              "analyze": lambda: analyze(tracks)}[command]
        per_row[n] = _cpu_per_row(fn, n * ROWS, repeats=max(1, 30_000 // (n * ROWS)))
    total = {n: per_row[n] * n * ROWS for n in SIZES}
    # marginal cost per row between consecutive sizes: constant when time = fixed + rows x cost
    marginal = [(total[b] - total[a]) / ((b - a) * ROWS) for a, b in zip(SIZES[:-1], SIZES[1:])]
    fixed = total[SIZES[0]] - marginal[-1] * SIZES[0] * ROWS
    text = (", ".join(f"{n} tracks {1e6 * t:.2f} us/row" for n, t in per_row.items())
            + "; marginal " + ", ".join(f"{1e6 * m:.2f}" for m in marginal) + f" us/row; fixed cost {1e3 * fixed:.1f} ms")
    print(f"\n{command}: {text}")
    assert max(marginal) <= SPREAD * min(marginal), text  # time proportional to rows, not growing with tracks
    assert fixed <= FIXED_COST_S, text


@pytest.mark.slow
def test_bench_analyze_end_to_end_with_stages(tmp_path):
    """``analyze`` of ``SPERMTRACK_BENCH_TRACKS`` (default 10⁴) tracks x 2,000 frames, stage by stage.

    Prints the wall and CPU time of reading the Parquet file, the observables, CASA, the path
    modes and of the whole :func:`~spermtrack.analysis.analyze` in one process and with
    ``SPERMTRACK_BENCH_JOBS`` workers (default all cores; their CPU time too), the CPU time per
    track and the ratio of the whole analysis to the observables alone, and the load average
    (the machine may be shared); the issue's goal is 60 s on 2 cores.
    """
    import os

    from spermtrack.io import read_tracks, write_tracks

    n = int(os.environ.get("SPERMTRACK_BENCH_TRACKS", "10000"))
    jobs = int(os.environ.get("SPERMTRACK_BENCH_JOBS", "0"))
    path = write_tracks(make_population(n, n_frames=2000), tmp_path / "population.parquet")
    default_classifier()
    lines = []

    stage_cpu = {}
    cpu_start = time.process_time()

    def timed(name, fn):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        stage_cpu[name] = time.process_time() - c0
        lines.append(f"{name:<28} {time.perf_counter() - w0:7.1f} s wall {stage_cpu[name]:7.1f} s CPU")
        return out

    tracks = timed("read", lambda: read_tracks(path))
    obs = timed("observables", lambda: estimate(tracks))
    timed("CASA", lambda: casa(tracks))
    timed("path modes", lambda: classify(tracks))
    one = timed("analyze, one process", lambda: analyze(tracks))
    from spermtrack.parallel import shutdown_pool

    c0 = os.times()
    many = timed(f"analyze, n_jobs={jobs}", lambda: analyze(tracks, n_jobs=jobs))
    shutdown_pool()  # the workers' CPU time is counted once they have exited
    c1 = os.times()
    workers_cpu = c1.children_user - c0.children_user + c1.children_system - c0.children_system
    lines.append(f"{'  of which the workers':<28} {'':>7}        {workers_cpu:7.1f} s CPU")
    per_track = 1e3 * (time.process_time() - cpu_start) / n
    print(f"\n{n} tracks x 2000 frames (CPU: this process, and the workers where said); load average "
          f"{os.getloadavg()[0]:.1f}\n" + "\n".join(lines)
          + f"\nobservables {1e3 * stage_cpu['observables'] / n:.1f} ms CPU per track; analyze in one process "
          f"{1e3 * stage_cpu['analyze, one process'] / n:.1f} ms CPU per track, "
          f"{stage_cpu['analyze, one process'] / stage_cpu['observables']:.2f} x the observables alone")
    assert per_track > 0
    assert len(one) == n and (obs["status"] == "ok").all()
    import pandas as pd

    pd.testing.assert_frame_equal(one, many)
