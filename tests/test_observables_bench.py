"""Benchmark (slow): ``spermtrack analyze`` on 10,000 tracks x 2,000 frames (issue 4 target: <= 60 s, 2 cores).

Run: ``python -m pytest -q -m slow tests/test_observables_bench.py --benchmark-enable -s``
(``SPERMTRACK_BENCH_TRACKS`` overrides the number of tracks). Prints the wall time of the
whole command: reading the Parquet file, estimating with bootstrap (200 replicates) on all
cores, writing the results.
"""
import os
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.io import write_tracks
from spermtrack.orientation import QUAT_COLUMNS

from _observables_helpers import Screw


def make_population(n_tracks: int, n_frames: int = 2000, fps: float = 100.0, seed: int = 0) -> Tracks:
    """``n_tracks`` noisy copies of one swimmer, each rigidly rotated and moved (sigma 3 deg, 0.2 um)."""
    rng = np.random.default_rng(seed)
    sc = Screw(theta_deg=25.0)
    base = sc.table(fps=fps, beats=(n_frames - 1) * sc.beat_hz / fps)
    x0 = base[["x", "y", "z"]].to_numpy(float)
    r0 = Rotation.from_quat(base[QUAT_COLUMNS].to_numpy(float), scalar_first=True)
    Q = Rotation.random(n_tracks, random_state=seed)
    pos = np.einsum("tij,nj->tni", Q.as_matrix(), x0) + rng.normal(0, 0.2, (n_tracks, n_frames, 3))
    noise = Rotation.from_rotvec(rng.normal(0, np.radians(3.0), (n_tracks * n_frames, 3)))
    rot = Rotation.concatenate([Q[i] * r0 for i in range(n_tracks)]) * noise
    q = rot.as_quat(scalar_first=True)
    ids = np.repeat(np.array([f"cell{i:05d}" for i in range(n_tracks)]), n_frames)
    df = pd.DataFrame({"track_id": ids, "t": np.tile(base["t"].to_numpy(), n_tracks),
                       "x": pos[..., 0].ravel(), "y": pos[..., 1].ravel(), "z": pos[..., 2].ravel(),
                       "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})
    return Tracks(df, {"fps": fps, "beat_frequency_hz": sc.beat_hz, "units": {"length": "um", "time": "s"}})


@pytest.mark.slow
def test_bench_analyze_10k(tmp_path, benchmark):
    n = int(os.environ.get("SPERMTRACK_BENCH_TRACKS", "10000"))
    path = tmp_path / "population.parquet"
    write_tracks(make_population(n), path)
    out = tmp_path / "obs.parquet"
    cmd = [sys.executable, "-m", "spermtrack", "analyze", str(path), "-o", str(out)]

    def run():
        t0 = time.perf_counter()
        subprocess.run(cmd, check=False, capture_output=True)
        return time.perf_counter() - t0

    wall = benchmark.pedantic(run, rounds=1, iterations=1)
    res = pd.read_parquet(out)
    assert len(res) == n and (res["status"] == "ok").all()
    print(f"\nspermtrack analyze: {n} tracks x 2000 frames in {wall:.1f} s wall "
          f"({os.cpu_count()} CPUs visible)")
