"""`spermtrack build-lut` and `spermtrack infer-asymmetry` (thin CLI over spermtrack.lut)."""
import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from spermtrack import lut
from spermtrack.cli import app

STANDIN = "_lut_helpers:standin_point"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "example_tracks.csv"
runner = CliRunner()


def _build_args(out, extra=()):
    return ["build-lut", "--model", "xyz,kappa", "--k", "pi,2pi", "--B", "0:0.5:3", "--alpha", "1e-3:1:4:log",
            "--kappa0", "0:0.6:3", "--tau", "1e-2:20:4:log", "-o", str(out), "--jobs", "1",
            "--point-function", STANDIN, "--no-progress", "--format", "json", *extra]


def test_build_lut_command_writes_a_verified_table(tmp_path):
    out = tmp_path / "cli.parquet"
    r = runner.invoke(app, _build_args(out))
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert [s["family"] for s in summary] == ["xyz-kpi", "xyz-k2pi", "kappa"]
    assert all(s["points"] == 12 and s["failed"] == 0 for s in summary)
    t = lut.load(out)
    assert t.families == ["xyz-kpi", "xyz-k2pi", "kappa"]
    assert np.allclose(t.grid("xyz-kpi").alpha, [1e-3, 1e-2, 1e-1, 1])
    assert t.meta["command"].startswith("spermtrack ")


def test_build_lut_bad_axis_exits_2(tmp_path):
    r = runner.invoke(app, ["build-lut", "--B", "0:0.5", "-o", str(tmp_path / "x.parquet")])
    assert r.exit_code == 2
    assert "cannot parse axis" in r.output


def test_build_lut_honours_dask_scheduler_address(tmp_path, monkeypatch):
    seen = {}

    def fake_build(grids, **kw):
        seen.update(kw)
        raise OSError("stop here")

    monkeypatch.setattr(lut, "build", fake_build)
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:1")
    r = runner.invoke(app, _build_args(tmp_path / "y.parquet"))
    assert r.exit_code == 2 and seen["scheduler"] == "tcp://127.0.0.1:1"
    r = runner.invoke(app, _build_args(tmp_path / "y.parquet", ["--scheduler", "tcp://10.0.0.1:8786"]))
    assert seen["scheduler"] == "tcp://10.0.0.1:8786"


def test_infer_asymmetry_refuses_a_tampered_lut(tmp_path):
    out = tmp_path / "t.parquet"
    assert runner.invoke(app, _build_args(out)).exit_code == 0
    raw = out.read_bytes()
    out.write_bytes(raw[: len(raw) - 100])
    r = runner.invoke(app, ["infer-asymmetry", str(EXAMPLES), "--lut", str(out)])
    assert r.exit_code == 2
    assert "t.parquet: not a readable parquet file" in r.output.lower()  # the LUT is refused, not the tracks
    assert "t.parquet" in r.output


def test_best_keeps_tracks_that_no_family_fits(tmp_path):
    """--best never drops a track: a track without a fit keeps one row with its reason."""
    import pandas as pd
    from typer.testing import CliRunner

    from spermtrack import Tracks
    from spermtrack.cli import app
    from spermtrack.io import read_tracks, write_tracks

    tr = read_tracks(EXAMPLES)
    sub = tr.subset(tr.track_ids[:2])
    short = sub.data[sub.data["track_id"] == sub.track_ids[1]].iloc[:10]  # too short to estimate psi
    df = pd.concat([sub.data[sub.data["track_id"] == sub.track_ids[0]], short])
    path = write_tracks(Tracks(df, sub.meta), tmp_path / "mixed.csv")
    res = CliRunner().invoke(app, ["infer-asymmetry", str(path), "--best", "--format", "csv", "--n-boot", "20"])
    out = pd.read_csv(__import__("io").StringIO(res.stdout))
    assert list(out["track_id"]) == sub.track_ids
    assert out.loc[1, "lut_status"].startswith("cannot decide")


def test_infer_asymmetry_with_workers_equals_one_process(tmp_path, monkeypatch):
    """With --jobs 2 both the observables and the inference (the larger cost) run in the workers,
    for their own whole tracks: the tables are those of one process, exactly."""
    import pandas as pd

    from spermtrack import parallel

    monkeypatch.setattr(parallel, "MIN_PARALLEL_ROWS", 0)  # the 7 example tracks are below the threshold
    calls = []
    original = parallel.map_tasks

    def counted(*args, **kwargs):
        calls.append(kwargs.get("n_jobs"))
        return original(*args, **kwargs)

    monkeypatch.setattr(parallel, "map_tasks", counted)
    out = {}
    try:
        for jobs in ("1", "2"):
            path = tmp_path / f"jobs{jobs}.parquet"
            r = runner.invoke(app, ["infer-asymmetry", str(EXAMPLES), "--n-boot", "10", "--model", "xyz-kpi",
                                    "--jobs", jobs, "-o", str(path)])
            assert r.exit_code in (0, 1), r.output
            out[jobs] = pd.read_parquet(path)
    finally:
        parallel.shutdown_pool()
    assert calls == [2]  # one parallel map, over partitions of whole tracks, only with --jobs 2
    assert len(out["1"]) == 7
    pd.testing.assert_frame_equal(out["2"], out["1"], check_exact=True)
