"""Benchmarks (slow; speed claims go here, not in unit tests): LUT build and inference throughput.

Run: python -m pytest -q -m slow tests/test_lut_benchmark.py --benchmark-enable
Targets: a 300-point LUT builds in <= 2 min on 2 cores; inference on 1,000 tracks <= 10 s.
"""
import numpy as np
import pandas as pd
import pytest

from spermtrack import lut

pytestmark = pytest.mark.slow


def test_benchmark_build_300_points(benchmark, tmp_path):
    grid = lut.Grid("xyz", k=2 * np.pi, B=np.linspace(0, .5, 12), alpha=np.geomspace(1e-3, 1, 25))
    assert len(grid) == 300

    def run():
        return lut.build(grid, output=tmp_path / "b300.parquet", workers=2, progress=False, resume=False)

    table = benchmark.pedantic(run, rounds=1, iterations=1)
    assert table.meta["n_failed"] == 0


@pytest.mark.skipif(not lut.default_lut_path().exists(), reason="default LUT not built yet")
def test_benchmark_infer_1000_tracks(benchmark):
    table = lut.load()
    rng = np.random.default_rng(3)
    rows = table.data[table.data.model == "xyz"].sample(1000, replace=True, random_state=3)
    se = 0.3
    obs = pd.DataFrame({"track_id": [f"t{i}" for i in range(1000)], "status": "ok", "orientation": "full",
                        "beat_frequency_source": "meta",
                        **{f"psi{i}_deg": rows[f"psi{i}_deg"].to_numpy() + rng.normal(0, se, 1000) for i in (1, 2, 3)},
                        **{f"psi{i}_deg_se": se for i in (1, 2, 3)},
                        "dT_rot_beats": rows.dT_rot_beats.to_numpy(), "dT_rot_beats_se": 0.05 * rows.dT_rot_beats.to_numpy()})
    res = benchmark.pedantic(lambda: lut.infer(obs, table), rounds=1, iterations=1)
    assert len(res) == 1000 * len(table.families)
