"""``spermtrack analyze``: one row per track, output contract, exit codes."""
import json

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from spermtrack.cli import app
from spermtrack.io import write_tracks
from spermtrack.observables import COLUMNS

from _observables_helpers import Screw, tracks_of

runner = CliRunner()


def _write(tmp_path, frames, name="tracks.csv", **meta):
    path = tmp_path / name
    write_tracks(tracks_of(frames, **meta), path)
    return path


def test_analyze_json_one_row_per_track(tmp_path):
    sc = Screw()
    frames = [sc.table(fps=100, beats=25, track_id=f"c{i}", noise_orient_deg=1, rng=np.random.default_rng(i))
              for i in range(3)]
    path = _write(tmp_path, frames)
    res = runner.invoke(app, ["analyze", str(path), "--format", "json", "--n-boot", "30", "-j", "1"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [r["track_id"] for r in rows] == ["c0", "c1", "c2"]
    assert list(rows[0])[:len(COLUMNS)] == COLUMNS  # observables first, then the CASA/mode columns
    assert "casa_status" in rows[0]
    ex = sc.exact()
    assert all(abs(r["psi1_deg"] - ex["psi1_deg"]) < 0.5 for r in rows)


def test_analyze_bad_track_exit_1_and_file_output(tmp_path):
    sc = Screw()
    frames = [sc.table(fps=100, beats=25, track_id="good"), sc.table(fps=100, beats=25, track_id="short").iloc[:8]]
    path = _write(tmp_path, frames)
    out = tmp_path / "obs.parquet"
    res = runner.invoke(app, ["analyze", str(path), "-o", str(out), "--n-boot", "20"])
    assert res.exit_code == 1
    df = pd.read_parquet(out)
    assert len(df) == 2
    assert df.set_index("track_id").loc["good", "status"] == "ok"
    assert "too short" in df.set_index("track_id").loc["short", "status"]


def test_analyze_unreadable_exit_2(tmp_path):
    res = runner.invoke(app, ["analyze", str(tmp_path / "missing.csv")])
    assert res.exit_code == 2


def test_analyze_takes_import_options(tmp_path):
    """Any importable file can be analysed directly: here a generic CSV in mm with a frame column."""
    sc = Screw()
    df = sc.table(fps=100, beats=25, track_id="c0")
    raw = pd.DataFrame({"cell": df["track_id"], "frame": np.arange(len(df)), "X": df["x"] / 1000.0,
                        "Y": df["y"] / 1000.0, "Z": df["z"] / 1000.0})
    path = tmp_path / "lab.csv"
    raw.to_csv(path, index=False)
    res = runner.invoke(app, ["analyze", str(path), "--map", "track_id=cell,frame=frame,x=X,y=Y,z=Z",
                              "--fps", "100", "--units", "mm", "--format", "json", "--n-boot", "0", "-j", "1"])
    assert res.exit_code in (0, 1), res.output
    row = json.loads(res.stdout)[0]
    assert row["track_id"] == "c0" and row["fps"] == 100.0
    assert abs(row["VSL_3d"] - np.linalg.norm(df[["x", "y", "z"]].iloc[-1] - df[["x", "y", "z"]].iloc[0])
               / (len(df) - 1) * 100) < 1e-6 * max(1.0, row["VSL_3d"])
