"""Regression tests for the hardening of the LUT store and build (issue 14 items 9 and 13)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spermtrack import lut
from spermtrack.lut.build import LINE_HASH, journal_path
from spermtrack.lut.store import LUTError, content_hash, metadata_key, write_lut

STANDIN = "_lut_helpers:standin_point"
ROOT = Path(__file__).resolve().parents[1]


def small_grids():
    return [lut.Grid("xyz", k=2 * np.pi, B=[0.0, 0.2, 0.4], alpha=[0.01, 0.1]),
            lut.Grid("kappa", kappa0=[0.0, 0.3], tau=[0.1, 1.0])]


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    out = tmp_path_factory.mktemp("lut") / "t.parquet"
    return lut.build(small_grids(), output=out, workers=1, point_function=STANDIN, progress=False)


# ---------------------------------------------------------------- item 9: malformed metadata, valid hash
@pytest.mark.parametrize("edit", [
    lambda m: m.update(families="xyz"),
    lambda m: m.update(families=[]),
    lambda m: m["families"][0].pop("model"),
    lambda m: m["families"][0].update(model="spline"),
    lambda m: m["families"][0].update(asymmetry=[0.0, 0.2]),  # grid no longer matches the rows
    lambda m: m["families"].append(m["families"][0]),
    lambda m: m["families"].pop(),  # rows of a family the metadata does not describe
    lambda m: m["families"].__setitem__(0, [1, 2]),
])
def test_malformed_families_with_a_valid_hash_are_refused(table, tmp_path, edit):
    meta = json.loads(json.dumps(table.meta))
    edit(meta)
    out = write_lut(table.data, meta, tmp_path / "bad.parquet")  # recomputes the content hash
    with pytest.raises(LUTError, match="bad.parquet"):
        lut.load(out)


def test_deeply_nested_or_non_object_metadata_is_refused(table, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    for raw, match in [(b"[" * 50_000 + b"]" * 50_000, "deep"), (b"[1, 2]", "JSON object")]:
        t = pa.Table.from_pandas(table.data, preserve_index=False)
        t = t.replace_schema_metadata({metadata_key(): raw})
        pq.write_table(t, tmp_path / "n.parquet")
        with pytest.raises(LUTError, match=match):
            lut.load(tmp_path / "n.parquet")


def test_the_valid_table_still_loads(table):
    again = lut.load(table.path)
    assert again.meta["content_hash"] == content_hash(again.data, again.meta)


# ---------------------------------------------------------------- item 13: journal lines carry a hash
def interrupted(tmp_path, n=5):
    out = tmp_path / "j.parquet"
    assert lut.build(small_grids(), output=out, workers=1, point_function=STANDIN, progress=False,
                     max_new_points=n) is None
    return out, journal_path(out)


def test_journal_lines_carry_their_own_hash(tmp_path):
    out, j = interrupted(tmp_path)
    recs = [json.loads(s) for s in j.read_text().splitlines()[1:]]
    assert len(recs) == 5 and all(len(r[LINE_HASH]) == 64 for r in recs)


def test_an_edited_journal_value_is_recomputed_not_trusted(table, tmp_path):
    out, j = interrupted(tmp_path)
    lines = j.read_text().splitlines()
    rec = json.loads(lines[2])
    rec["psi1_deg"] = 123.456  # a value edited by hand; its line hash is now wrong
    lines[2] = json.dumps(rec)
    j.write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match="fail their hash check"):
        t = lut.build(small_grids(), output=out, workers=1, point_function=STANDIN, progress=False)
    assert 123.456 not in t.data["psi1_deg"].to_numpy()
    pd.testing.assert_frame_equal(t.data.drop(columns="elapsed_s"), table.data.drop(columns="elapsed_s"))


def test_a_forged_line_for_a_point_outside_the_grid_is_ignored(table, tmp_path):
    from spermtrack.lut.build import _journal_line

    out, j = interrupted(tmp_path)
    rec = json.loads(j.read_text().splitlines()[1])
    rec.pop(LINE_HASH)
    with open(j, "a") as fh:  # right hash, but a grid point that does not exist
        fh.write(_journal_line({**rec, "i_asym": 99}))
    t = lut.build(small_grids(), output=out, workers=1, point_function=STANDIN, progress=False)
    pd.testing.assert_frame_equal(t.data.drop(columns="elapsed_s"), table.data.drop(columns="elapsed_s"))


# ---------------------------------------------------------------- item 13: workers die with the parent
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                cmd = (d / "cmdline").read_bytes()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid and b"spawn_main" in cmd:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_killing_the_build_parent_ends_its_workers(tmp_path):
    out = tmp_path / "k.parquet"
    code = ("import sys\n"
            "from spermtrack import lut\n"
            "from test_harden_lut import small_grids\n"
            "if __name__ == '__main__':\n"
            "    lut.build(small_grids(), output=sys.argv[1], workers=2, progress=False,\n"
            "              settings={'sleep_s': 2.0}, point_function='_lut_helpers:slow_standin_point')\n")
    script = tmp_path / "run.py"
    script.write_text(code)
    proc = subprocess.Popen([sys.executable, str(script), str(out)], cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT / "tests") + os.pathsep
                                 + os.environ.get("PYTHONPATH", "")})
    kids: list[int] = []
    try:
        deadline = time.time() + 60
        while time.time() < deadline and len(kids) < 2:
            time.sleep(0.2)
            kids = _children(proc.pid)
        assert len(kids) == 2, "the build did not start its two workers"
        time.sleep(1.0)  # the workers are busy in a 2 s point
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=20)
        deadline = time.time() + 10
        while time.time() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.1)
        assert not any(_alive(k) for k in kids), "workers outlived their killed parent"
    finally:  # never leave a worker behind, whatever happened
        for k in kids:
            if _alive(k):
                os.kill(k, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()


# ---------------------------------------------------------------- item 2: inference isolates a failing fit
def test_infer_gives_a_failing_track_its_status_and_fits_the_others(monkeypatch):
    import importlib

    infer_mod = importlib.import_module("spermtrack.lut.infer")  # (spermtrack.lut.infer is also the function)

    obs = pd.DataFrame({"track_id": ["a", "b"], "status": "ok", "psi1_deg": [30.0, 31.0], "psi2_deg": [20.0, 21.0],
                        "psi3_deg": [80.0, 81.0], "psi1_deg_se": 1.0, "psi2_deg_se": 1.0, "psi3_deg_se": 1.0,
                        "dT_rot_beats": np.nan, "beat_frequency_source": "none"})
    real = infer_mod._infer_one

    def flaky(row, fm, *a):
        if row["track_id"] == "b":
            raise np.linalg.LinAlgError("Singular matrix")
        return real(row, fm, *a)

    monkeypatch.setattr(infer_mod, "_infer_one", flaky)
    out = infer_mod.infer(obs)
    b = out[out.track_id == "b"]
    assert len(b) == len(lut.load().families) and (b.lut_status == "failed: LinAlgError: Singular matrix").all()
    assert not out[out.track_id == "a"].lut_status.str.startswith("failed").any()
