"""`spermtrack beat`, `view` with a centreline and `infer-asymmetry`'s measured asymmetry, on a faulty synthetic export."""
import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from spermtrack.cli import app
from spermtrack.io.synthetic_spermq import ExportFaults

from _cli_helpers import EXAMPLE
from _spermq_sim import swimmer_export

runner = CliRunner()


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    folder = tmp_path_factory.mktemp("beat_cli")
    ex, truth = swimmer_export(folder, "human", faults=ExportFaults(), duration_s=1.0)
    return folder / "human_coordX.txt", truth


def _json(res):
    return json.loads(res.stdout[res.stdout.index("["):])


def test_beat_per_cell_json(export):
    path, truth = export
    res = runner.invoke(app, ["beat", str(path), "--fps", "500", "--format", "json"])
    assert res.exit_code == 0, res.output
    row = _json(res)[0]
    ex = truth.meta["simulation"]["exact_track_units"]
    assert row["beat_status"] == "ok" and abs(row["beat_frequency_hz"] - 20.0) < 0.4
    roll = ex["roll_per_beat_deg"] / 360 * 20.0
    assert abs(row["roll_hz"] - roll) < 0.05 * abs(roll)


def test_beat_options_per_beat_fit_kymographs(export, tmp_path):
    path, _ = export
    res = runner.invoke(app, ["beat", str(path), "--fps", "500", "--per-beat", "--format", "csv"])
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("human,")]
    assert 16 <= len(lines) <= 18                       # 1 s at 20 Hz, less the windows near the ends
    out = tmp_path / "cells.csv"
    res = runner.invoke(app, ["beat", str(path), "--fps", "500", "--fit", "both", "--kymographs", str(tmp_path / "ky"),
                              "-o", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out)
    assert {"xyz_A", "xyz_alpha", "kappa_kappa0", "kappa_kappa0_lo", "kappa_kappa0_hi"} <= set(df.columns)
    assert abs(df["xyz_alpha"].iloc[0] - 0.3) < 0.05
    assert (tmp_path / "ky" / "human_kymograph.png").stat().st_size > 10_000


def test_beat_band_edge_is_reported_and_bad_arguments_exit_2(export, tmp_path):
    path, _ = export
    res = runner.invoke(app, ["beat", str(path), "--fps", "500", "--band", "25:60", "--format", "json"])
    assert res.exit_code == 1
    assert _json(res)[0]["beat_status"] in ("outside_band", "band_edge")
    assert runner.invoke(app, ["beat", str(path), "--fps", "500", "--band", "25"]).exit_code == 2
    assert runner.invoke(app, ["beat", str(path), "--fps", "500", "--fit", "spline"]).exit_code == 2
    plain = tmp_path / "plain.csv"
    pd.DataFrame({"track_id": "a", "t": np.arange(5) / 10, "x": 0.0, "y": 0.0, "z": 0.0}).to_csv(plain, index=False)
    res = runner.invoke(app, ["beat", str(plain)])
    assert res.exit_code == 2 and "centreline" in res.output


def test_view_draws_the_imported_centreline_and_infer_shows_the_measured_asymmetry(export, tmp_path):
    from spermtrack.viz import rrd_summary

    path, _ = export
    table = tmp_path / "cell.parquet"
    assert runner.invoke(app, ["convert", str(path), "--fps", "500", "-o", str(table)]).exit_code in (0, 1)
    rrd = tmp_path / "cell.rrd"
    res = runner.invoke(app, ["view", str(table), "-o", str(rrd), "--no-casa", "--no-modes"])
    assert res.exit_code in (0, 1), res.output
    entities = set(rrd_summary(rrd)["entity"])
    assert any(e.endswith("/flagellum") and e.startswith("/world") for e in entities)
    assert any(e.endswith("/flagellum") and e.startswith("/body") for e in entities)
    res = runner.invoke(app, ["infer-asymmetry", str(table), "--n-boot", "0", "--format", "csv"])
    assert "measured on the centreline" in res.output
    assert "measured_kappa0" in res.stdout


def test_movie_of_the_lab_data(export, tmp_path):
    from spermtrack.io import read_tracks
    from spermtrack.viz import movie_from_tracks

    path, _ = export
    tracks = read_tracks(path, fps=500.0)
    info = movie_from_tracks(tracks, tmp_path / "cell.mp4", every=25, size=(320, 160))
    assert info["frames"] >= 15 and (tmp_path / "cell.mp4").stat().st_size > 1000
    with pytest.raises(ValueError, match="has no centreline"):
        movie_from_tracks(tracks, tmp_path / "x.mp4", track_id="nope")


def test_axis_fit_option_reaches_the_import_and_is_ignored_by_other_formats(export):
    """``--axis-fit`` picks the head axis of a centreline import (the old proximal slope is biased
    high in psi3, the default is not); a format with its own orientation ignores it."""
    path, truth = export
    psi3_true = truth.meta["simulation"]["exact_track_units"]["psi3_deg"]
    psi3 = {}
    for how in ("auto", "slope"):
        res = runner.invoke(app, ["analyze", str(path), "--fps", "500", "--axis-fit", how, "--format", "json"])
        assert res.exit_code in (0, 1), res.output
        psi3[how] = _json(res)[0]["psi3_deg"]
    assert abs(psi3["auto"] - psi3_true) < 2.0
    assert psi3["slope"] - psi3_true > 3.0  # the beat's swing adds to the precession cone
    res = runner.invoke(app, ["beat", str(path), "--fps", "500", "--axis-fit", "slope", "--format", "json"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["casa", str(EXAMPLE), "--axis-fit", "slope", "--format", "csv"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["analyze", str(path), "--axis-fit", "bogus"])
    assert res.exit_code == 2 and "axis-fit" in res.output
