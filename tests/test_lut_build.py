"""LUT build driver: local pool, Dask (LocalCluster and a separate scheduler+worker), failures, resume."""
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spermtrack import lut
from spermtrack.lut.build import journal_path
from spermtrack.lut.store import POINT_COLUMNS, LUTError
from _lut_helpers import standin_exact

STANDIN = "_lut_helpers:standin_point"
ROOT = Path(__file__).resolve().parents[1]


def grids():
    # 2 families, 24 points: enough to exercise ordering across workers
    return [lut.Grid("xyz", k=2 * np.pi, B=np.linspace(0, .5, 4), alpha=np.geomspace(1e-3, 1, 4)),
            lut.Grid("kappa", kappa0=[0.0, 0.3], tau=np.geomspace(1e-2, 20, 4))]


def values(table):
    """Everything but the wall-time column (which differs run to run)."""
    return table.data.drop(columns=["elapsed_s"])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref.parquet"
    return lut.build(grids(), output=out, workers=1, point_function=STANDIN, progress=False)


def test_reference_table_holds_the_point_function_values(reference):
    d = reference.data
    assert len(d) == 24 and (d.status == "ok").all()
    row = d[(d.family == "xyz-k2pi") & (d.i_asym == 2) & (d.i_oop == 1)].iloc[0]
    ex = standin_exact("xyz", 2 * np.pi, row.B, row.alpha)
    assert row.psi1_deg == ex["psi1_deg"] and row.dT_rot_beats == ex["dT_rot_beats"]
    assert row.U_b_mean_z == ex["U_b_mean"][2]
    assert list(d.columns[: len(POINT_COLUMNS)]) == POINT_COLUMNS
    assert not journal_path(reference.path).exists()


def test_process_pool_equals_serial(reference, tmp_path):
    par = lut.build(grids(), output=tmp_path / "par.parquet", workers=2, point_function=STANDIN, progress=False)
    pd.testing.assert_frame_equal(values(par), values(reference))


def test_failed_points_are_recorded_not_fatal(tmp_path):
    settings = {"fail_at": [["xyz-k2pi", 1, 2], ["kappa", 0, 0]]}
    t = lut.build(grids(), output=tmp_path / "f.parquet", workers=1, point_function=STANDIN, progress=False,
                  settings=settings)
    bad = t.data[t.data.status == "failed"]
    assert len(bad) == 2 and t.meta["n_failed"] == 2
    assert bad.error.str.contains("RuntimeError: stand-in failure").all()
    assert bad.psi1_deg.isna().all()
    assert (t.data.status == "ok").sum() == 22 and (t.data.error[t.data.status == "ok"] == "").all()


def test_resumed_build_equals_uninterrupted(reference, tmp_path):
    out = tmp_path / "resume.parquet"
    assert lut.build(grids(), output=out, workers=1, point_function=STANDIN, progress=False,
                     max_new_points=9) is None
    j = journal_path(out)
    assert j.exists() and not out.exists()
    # an interruption mid-write leaves a cut line: it is ignored and that point recomputed
    with open(j, "a") as fh:
        fh.write('{"family": "xyz-k2pi", "i_asym": 3, "i_o')
    assert lut.build(grids(), output=out, workers=2, point_function=STANDIN, progress=False,
                     max_new_points=5) is None
    n_lines = len([ln for ln in j.read_text().splitlines() if ln.strip()])
    assert n_lines == 1 + 14  # header + 9 + 5 points; the cut line was dropped
    done = lut.build(grids(), output=out, workers=1, point_function=STANDIN, progress=False)
    pd.testing.assert_frame_equal(values(done), values(reference))
    assert not j.exists()


def test_resume_refuses_a_journal_of_another_grid(tmp_path):
    out = tmp_path / "x.parquet"
    lut.build(grids(), output=out, workers=1, point_function=STANDIN, progress=False, max_new_points=3)
    other = [lut.Grid("xyz", k=np.pi, B=[0, .1], alpha=[.1, 1])]
    with pytest.raises(LUTError, match="different grid"):
        lut.build(other, output=out, workers=1, point_function=STANDIN, progress=False)
    t = lut.build(other, output=out, workers=1, point_function=STANDIN, progress=False, resume=False)
    assert len(t) == 4


def test_progress_goes_to_stderr_not_stdout(tmp_path, capfd):
    lut.build(grids()[:1], output=tmp_path / "p.parquet", workers=1, point_function=STANDIN, progress=True)
    out, err = capfd.readouterr()
    assert out == ""
    assert "building LUT" in err and "16/16" in err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_separate_dask_scheduler_and_worker(reference, tmp_path):
    pytest.importorskip("distributed")
    dask_exe = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    if dask_exe is None:
        pytest.skip("the dask command is not installed")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    log = open(tmp_path / "dask.log", "w")
    procs = [subprocess.Popen([dask_exe, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=log, stderr=log, env=env, cwd=tmp_path)]
    try:
        time.sleep(1.0)
        procs.append(subprocess.Popen([dask_exe, "worker", addr, "--nworkers", "1", "--nthreads", "1", "--no-nanny",
                                       "--no-dashboard"], stdout=log, stderr=log, env=env, cwd=tmp_path))
        from distributed import Client

        with Client(addr, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        out = tmp_path / "dask.parquet"
        # by address, as the CLI passes it (the driver opens and closes its own client)
        t = lut.build(grids(), output=out, scheduler=addr, point_function=STANDIN, progress=False)
        pd.testing.assert_frame_equal(values(t), values(reference))
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        log.close()


def test_killed_build_resumes_to_the_same_table(reference, tmp_path):
    """A real interruption: the build process is killed mid-way, then the same build resumes."""
    import signal

    out = tmp_path / "killed.parquet"
    log = tmp_path / "calls.log"
    settings = {"sleep_s": 0.1, "call_log": str(log)}
    code = ("import sys, numpy as np\n"
            "from spermtrack import lut\n"
            "from test_lut_build import grids\n"
            "if __name__ == '__main__':\n"
            f"    lut.build(grids(), output=sys.argv[1], workers=1, progress=False, settings={settings!r},\n"
            "              point_function='_lut_helpers:slow_standin_point')\n")
    script = tmp_path / "run_build.py"
    script.write_text(code)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, str(script), str(out)], env=env, cwd=ROOT)
    j = journal_path(out)
    deadline = time.time() + 60
    while time.time() < deadline and (not j.exists() or len(j.read_text().splitlines()) < 6):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=20)
    assert not out.exists() and j.exists()
    n_done = len(j.read_text().splitlines()) - 1
    assert 5 <= n_done < 24
    t = lut.build(grids(), output=out, workers=1, progress=False, settings=settings,
                  point_function="_lut_helpers:slow_standin_point")
    calls = log.read_text().splitlines()
    # every point evaluated once, except at most the one in flight when the process was killed
    assert 24 <= len(calls) <= 25 and len(set(calls)) == 24
    pd.testing.assert_frame_equal(values(t), values(reference))
    assert not j.exists()


COARSE = {"discretisation": {"head_force_n": 2, "head_quad_n": 4, "flag_force": 12, "flag_quad": 30}, "n_phases": 8}


def coarse_grids():
    return [lut.Grid("xyz", k=2 * np.pi, B=[0.0, 0.1, 0.2, 0.3, 0.45], alpha=[0.05, 0.6]),
            lut.Grid("kappa", kappa0=[0.0, 0.15, 0.3, 0.45, 0.6], tau=[0.5, 5.0])]


def test_real_simulator_local_pool_and_dask_agree(tmp_path):
    """The real point function (sim + CASA) at a coarse discretisation: pool and LocalCluster agree."""
    distributed = pytest.importorskip("distributed")
    local = lut.build(coarse_grids(), output=tmp_path / "local.parquet", workers=2, progress=False, settings=COARSE)
    assert len(local) == 20 and local.meta["n_failed"] == 0
    assert local.meta["discretisation"]["flag_force"] == 12 and local.meta["n_phases"] == 8
    assert local.meta["track"]["flagellum_length_um"] == 45.0
    d = local.data
    assert np.allclose(d.loc[d.asymmetry == 0, ["psi1_deg", "psi2_deg"]], 90.0, atol=1e-6)  # symmetric beats
    assert (np.abs(d.loc[d.asymmetry >= 0.2, "psi1_deg"] - 90) > 0.1).all()
    assert d["casa_VCL_3d"].gt(0).all() and d["casa_VCL_dev"].le(1e-9).all()  # a projection never lengthens a path
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        remote = lut.build(coarse_grids(), output=None, scheduler=client, progress=False, settings=COARSE)
    pd.testing.assert_frame_equal(values(remote), values(local), check_exact=False, rtol=1e-9, atol=1e-12)
