"""One parallel helper: local spawn pool and Dask give the one-process tables, track for track."""
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from spermtrack import Tracks, parallel
from spermtrack.analysis import analyze, infer_asymmetry
from spermtrack.casa import casa
from spermtrack.classify import classify

from test_observables_bench import make_population


def _double(x):
    return 2 * x


def _square(x):
    if x == 7:
        raise ValueError("seven")
    return x * x


@pytest.fixture(scope="module")
def tracks():
    pop = make_population(10, n_frames=300)
    data = pop.data.copy()
    short = data[data["track_id"] == "cell00001"].iloc[:15].assign(track_id="short")  # too short for most parts
    gap = data[data["track_id"] == "cell00002"].assign(track_id="gap")
    gap.loc[gap.index[40], "x"] = np.nan
    return Tracks(pd.concat([data, short, gap], ignore_index=True), pop.meta)


def test_map_tasks_keeps_order_and_raises_task_errors():
    assert parallel.map_tasks(_square, range(6), n_jobs=2) == [0, 1, 4, 9, 16, 25]
    seen = []
    assert parallel.map_tasks(_square, [3, 1], n_jobs=1, progress=lambda d, n: seen.append((d, n))) == [9, 1]
    assert seen == [(1, 2), (2, 2)]
    with pytest.raises(ValueError, match="seven"):
        parallel.map_tasks(_square, [1, 7, 2], n_jobs=2)


def test_partitions_cut_between_whole_tracks_in_order(tracks):
    parts = parallel.partitions(tracks, 5)
    assert 1 < len(parts) <= 5
    assert [t for p in parts for t in p.track_ids] == tracks.track_ids
    assert sum(len(p.data) for p in parts) == len(tracks.data)
    assert all(p.meta == tracks.meta for p in parts)


def test_small_inputs_stay_in_process(tracks):
    assert not parallel.parallel_worth_it(tracks, n_jobs=2)  # 3,000 rows: starting workers costs more
    assert parallel.parallel_worth_it(tracks, n_jobs=1, scheduler="local")
    assert parallel.n_workers(5, 3) == 3 and parallel.n_workers(0) >= 1


def _tables(tracks, **how):
    obs, inf = infer_asymmetry(tracks, n_boot=20, **how)
    return {"casa": casa(tracks, **how), "classify": classify(tracks, **how),
            "analyze": analyze(tracks, n_boot=20, **how), "observables": obs, "inference": inf}


@pytest.fixture(scope="module")
def serial(tracks):
    return _tables(tracks)


def _same(a: dict, b: dict):
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], obj=name)


def test_worker_processes_give_the_one_process_tables(tracks, serial, monkeypatch):
    monkeypatch.setattr(parallel, "MIN_PARALLEL_ROWS", 0)
    assert (serial["analyze"]["status"] == "ok").sum() >= 10 and len(serial["analyze"]) == 12
    _same(serial, _tables(tracks, n_jobs=2))


def test_dask_local_cluster_gives_the_one_process_tables(tracks, serial):
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        _same(serial, _tables(tracks, scheduler=client))


def test_dask_takes_tasks_from_a_generator_only_when_a_slot_is_free():
    """A streamed file on a cluster: the client holds the data of a few tasks, never of all."""
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    done, ahead = [0], []

    def tasks():
        for i in range(24):
            ahead.append(i - done[0])  # tasks taken but not finished when task i is taken
            yield i

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        out = parallel.map_tasks(_double, tasks(), scheduler=client, total=24,
                                 progress=lambda d, n: done.__setitem__(0, d))
    assert out == [2 * i for i in range(24)]  # in order
    limit = max(parallel.DASK_IN_FLIGHT_PER_WORKER * 1, parallel.DASK_MIN_IN_FLIGHT)
    assert len(ahead) == 24 and max(ahead) <= limit


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_separate_scheduler_and_two_workers_give_the_one_process_tables(tracks, serial, tmp_path):
    pytest.importorskip("distributed")
    from distributed import Client

    port = _free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.getcwd(), os.path.dirname(__file__),
                                                        os.environ.get("PYTHONPATH", "")])}
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        time.sleep(2)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "2",
                                       "--nthreads", "1", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
            _same(serial, _tables(tracks, scheduler=address))
            from typer.testing import CliRunner

            from spermtrack.cli import app
            from spermtrack.io import write_tracks

            src = write_tracks(tracks, tmp_path / "pop.parquet")
            res = CliRunner().invoke(app, ["casa", str(src), "--scheduler", address, "-o", str(tmp_path / "c.csv")])
            assert res.exit_code == 1, res.output  # the short and gapped tracks have a status
            via_cli = pd.read_csv(tmp_path / "c.csv")
            assert via_cli["track_id"].tolist() == serial["casa"]["track_id"].tolist()
            np.testing.assert_allclose(via_cli["VCL_3d"], serial["casa"]["VCL_3d"], rtol=1e-12)
        pd.testing.assert_frame_equal(serial["casa"], casa(tracks, scheduler="local"))  # a LocalCluster for one call
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)
