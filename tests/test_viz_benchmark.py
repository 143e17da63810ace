"""Benchmark (slow): a 100 000-sample track with orientation logs in <= 2 s (README figure).

Run: python -m pytest -q -m slow tests/test_viz_benchmark.py --benchmark-enable
"""
from __future__ import annotations

import pandas as pd
import pytest

from spermtrack import Tracks
from spermtrack.viz import log_tracks, rrd_summary

from _viz_helpers import observables_for, spinning_top

N = 100_000


@pytest.mark.slow
def test_log_100k_samples(benchmark, tmp_path):
    df, rot, axis = spinning_top(N, fps=500.0)
    tracks = Tracks(df, {"fps": 500.0})
    obs = observables_for({"cell1": (rot, axis)})
    casa = pd.DataFrame([{"track_id": "cell1", "VCL_3d": 70.0, "VAP_3d": 50.0, "VSL_3d": 40.0, "LIN_3d": 0.5}])
    path = tmp_path / "big.rrd"
    report = benchmark.pedantic(log_tracks, args=(tracks, path, obs, casa), rounds=3, iterations=1, warmup_rounds=1)
    assert report.viz_status.iloc[0] == "ok"
    summary = rrd_summary(path)
    assert summary.loc[summary.entity == "/world/cell1/frame", "rows"].sum() == N
    assert summary.loc[(summary.entity == "/plots/psi/cell1/psi3") & ~summary.static, "rows"].sum() == N
