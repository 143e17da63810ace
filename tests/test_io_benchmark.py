"""Benchmark (slow): validating a 1,000,000-row canonical CSV, streamed in chunks.

Run with ``python -m pytest -m slow tests/test_io_benchmark.py --benchmark-enable``; the CLI figure
(wall time and peak memory of ``spermtrack validate``) comes from ``examples/benchmark_validate.py``.
"""
import sys
from pathlib import Path

import pytest

from spermtrack import Tracks
from spermtrack.io import validate, write_tracks

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))


@pytest.mark.slow
def test_validate_million_rows(benchmark, tmp_path):
    from benchmark_validate import make_table

    path = write_tracks(Tracks(make_table(1_000_000, 1000), {"fps": 100.0}), tmp_path / "big.csv")
    problems = benchmark.pedantic(validate, args=(path,), rounds=1, iterations=1)
    assert problems == []
