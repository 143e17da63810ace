"""Benchmark (slow): ``classify`` on many tracks x 2,000 frames (target: 10,000 tracks in <= 15 s, 2 cores).

Run: ``python -m pytest -q -m slow tests/test_classify_bench.py --benchmark-enable -s``
(``SPERMTRACK_BENCH_TRACKS`` overrides the number of tracks, default 10,000;
``SPERMTRACK_BENCH_JOBS`` the worker processes, default all cores). Prints the wall time of
:func:`spermtrack.classify.classify` on the population of ``tests/test_observables_bench.py``
(noisy copies of one helical swimmer with full orientation, each rigidly rotated), the
default classifier already fitted.
"""
import os
import time

import pytest

from spermtrack.classify import classify, default_classifier

from test_observables_bench import make_population


@pytest.mark.slow
def test_bench_classify_many(benchmark):
    n = int(os.environ.get("SPERMTRACK_BENCH_TRACKS", "10000"))
    jobs = int(os.environ.get("SPERMTRACK_BENCH_JOBS", "0"))
    tracks = make_population(n)
    default_classifier()  # fitted once per process; not part of the timing

    def run():
        t0 = time.perf_counter()
        res = classify(tracks, n_jobs=jobs)
        return res, time.perf_counter() - t0

    res, wall = benchmark.pedantic(run, rounds=1, iterations=1)
    assert len(res) == n and res["mode_status"].str.startswith("ok").all()
    assert (res["mode"] == res["mode"].iloc[0]).all()  # one swimmer, rigidly moved: one mode
    print(f"\nclassify: {n} tracks x 2000 frames in {wall:.1f} s wall ({1e3 * wall / n:.2f} ms/track, "
          f"n_jobs={jobs}, {os.cpu_count()} CPUs visible)")
