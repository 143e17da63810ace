"""``spermtrack simulate``: output contract, units, files, argument errors."""
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

import sim
from spermtrack.cli import app
from spermtrack.cli.simulate import parse_wavenumber
from spermtrack.io import read_tracks

runner = CliRunner()


def run(*args):
    return runner.invoke(app, ["simulate", *args])


@pytest.mark.parametrize("text, value", [("pi", math.pi), ("2pi", 2 * math.pi), ("3*pi", 3 * math.pi),
                                         ("1.5pi", 1.5 * math.pi), ("7.5", 7.5), ("PI", math.pi)])
def test_parse_wavenumber(text, value):
    assert parse_wavenumber(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text", ["pie", "-2", "0", "nan", ""])
def test_parse_wavenumber_rejects(text):
    with pytest.raises(ValueError, match="--k"):
        parse_wavenumber(text)


def test_json_summary_matches_python_api(tmp_path):
    out = tmp_path / "tracks.csv"
    res = run("--model", "xyz", "--k", "3pi", "--B", "0.2", "--alpha", "0.5", "--beats", "4",
              "--samples-per-beat", "25", "--tracks-out", str(out), "--format", "json")
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert len(rows) == 1
    row = rows[0]
    ex = sim.simulate(sim.XYZWaveform(k=3 * np.pi, B=0.2, alpha=0.5)).exact
    for key in ("psi1_deg", "psi2_deg", "psi3_deg", "dT_rot_beats", "helix_radius", "pitch"):
        assert row[key] == pytest.approx(ex[key], rel=1e-12), key
    assert row["status"] == "ok" and row["param_k"] == pytest.approx(3 * np.pi)
    tracks = read_tracks(out)
    assert len(tracks.data) == 101 and tracks.meta["units"] == {"length": "L", "time": "beat"}
    assert tracks.meta["simulation"]["exact"]["psi1_deg"] == pytest.approx(ex["psi1_deg"], rel=1e-12)
    assert not tracks.problems


def test_dimensional_noisy_track(tmp_path):
    out = tmp_path / "noisy.parquet"
    args = ["--model", "kappa", "--kappa0", "0.3", "--tau", "2", "--length-um", "45", "--beat-hz", "20",
            "--fps", "50", "--duration-s", "2", "--noise-orient-deg", "3", "--noise-pos-um", "0.2",
            "--seed", "3", "--tracks-out", str(out), "--format", "json"]
    res = run(*args)
    assert res.exit_code == 0, res.output
    row = json.loads(res.stdout)[0]
    tracks = read_tracks(out)
    assert len(tracks.data) == 101 and tracks.meta["units"] == {"length": "um", "time": "s"}
    assert tracks.meta["fps"] == 50 and tracks.meta["simulation"]["noise"]["seed"] == 3
    ex = tracks.meta["simulation"]["exact"]
    assert row["helix_radius"] == pytest.approx(45 * ex["helix_radius"])  # summary in um
    assert row["dT_rot_s"] == pytest.approx(ex["dT_rot_beats"] / 20)
    first = tracks.data[["x", "y", "z"]].to_numpy().copy()
    assert run(*args).exit_code == 0  # same seed, same table
    np.testing.assert_array_equal(read_tracks(out).data[["x", "y", "z"]].to_numpy(), first)


def test_table_output_is_readable():
    res = run("--beats", "1", "--samples-per-beat", "10")
    assert res.exit_code == 0, res.output
    assert "psi1_deg" in res.stdout and "quantity" in res.stdout


@pytest.mark.parametrize("args, message", [
    (["--fps", "50", "--duration-s", "1"], "beat_hz"),
    (["--noise-pos-um", "0.1"], "--length-um"),
    (["--k", "two"], "--k"),
    (["--beats", "-1"], "beats"),
    (["--tracks-out", "tracks.txt"], ".csv, .parquet"),
])
def test_bad_arguments_exit_2(args, message):
    res = run(*args)
    assert res.exit_code == 2
    assert message in res.output
