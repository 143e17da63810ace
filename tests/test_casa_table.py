"""The per-track CASA table: status of bad tracks, sampling rate and window, classes, units, CLI."""
import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from spermtrack import Tracks
from spermtrack.casa import COLUMNS, CasaThresholds, casa, is_hyperactivated, motility_grade
from spermtrack.cli import app
from spermtrack.io import write_tracks

from _casa_helpers import as_tracks, helix, sinusoid


def _contract_columns():
    cols = ["track_id", "casa_status", "fps", "window_s"]
    for p in ["VCL", "VSL", "VAP", "LIN", "STR", "WOB", "ALH_mean", "ALH_max", "BCF"]:
        cols += [f"{p}_3d", f"{p}_2d", f"{p}_dev"]
    return cols + ["grade_3d", "grade_2d", "hyperactivated_3d", "hyperactivated_2d", "class_disagree",
                   "casa_frames_used", "casa_frames_filled", "casa_frames_rejected", "motility", "species"]


def test_columns_follow_the_contract():
    tab = casa(as_tracks({"h": helix(100.0)}, 100.0))
    assert list(tab.columns) == _contract_columns() == COLUMNS
    assert tab.attrs["units"]["VCL_3d"] == "um/s" and tab.attrs["units"]["ALH_max_2d"] == "um"
    assert tab.attrs["units"]["BCF_dev"] == "1" and tab.attrs["fps_source"] == "meta"


def test_bad_tracks_get_a_status_and_never_stop_the_others():
    good = helix(100.0)
    nan = good.copy()
    nan[10, 1] = np.nan
    tr = as_tracks({"a_good": good, "b_short": good[:2], "c_nan": nan, "d_good": good + 3}, 100.0)
    gap = tr.data.index[(tr.data.track_id == "d_good")][50:]
    tr.data.loc[gap, "t"] += 0.05  # five frames missing
    tab = casa(tr).set_index("track_id")
    assert list(tab.index) == ["a_good", "b_short", "c_nan", "d_good"]
    assert tab.loc["a_good", "casa_status"] == "ok" and np.isfinite(tab.loc["a_good", "VCL_3d"])
    assert "too short" in tab.loc["b_short", "casa_status"]
    assert "non-finite positions at rows" in tab.loc["c_nan", "casa_status"]
    row = tr.data.index[(tr.data.track_id == "c_nan")][10]
    assert str(row) in tab.loc["c_nan", "casa_status"]
    assert "time steps do not match fps" in tab.loc["d_good", "casa_status"]
    for tid in ["b_short", "c_nan", "d_good"]:
        assert tab.loc[tid, ["VCL_3d", "VCL_2d", "BCF_dev"]].isna().all()
        assert pd.isna(tab.loc[tid, "grade_3d"]) and pd.isna(tab.loc[tid, "class_disagree"])


def test_track_shorter_than_window_keeps_what_it_can():
    tab = casa(as_tracks({"s": helix(100.0)[:12]}, 100.0), window_s=0.2).iloc[0]
    assert "not longer than the averaging window" in tab.casa_status
    assert np.isfinite(tab.VCL_3d) and np.isfinite(tab.LIN_2d)
    assert np.isnan(tab.VAP_3d) and np.isnan(tab.ALH_mean_2d)


def test_fps_from_timestamps_is_announced_and_never_guessed():
    tr = as_tracks({"a": helix(100.0)}, 100.0)
    tr.meta.pop("fps")
    with pytest.warns(UserWarning, match="from the uniform timestamps"):
        tab = casa(tr)
    assert tab.attrs["fps_source"] == "timestamps" and tab.fps.iloc[0] == pytest.approx(100.0)
    tr.data.loc[5:, "t"] += 0.003
    with pytest.raises(ValueError, match="no sampling rate"):
        casa(tr)
    assert casa(tr, fps=100.0).attrs["fps_source"] == "argument"


def test_default_window_is_one_beat_else_a_sixth_of_a_second():
    p = sinusoid(500.0, 10.0)
    assert casa(as_tracks({"a": p}, 500.0)).window_s.iloc[0] == pytest.approx(1 / 6)
    beat = casa(as_tracks({"a": p}, 500.0, {"beat_frequency_hz": 10.0})).iloc[0]
    assert beat.window_s == pytest.approx(0.1)
    assert beat.VAP_2d == pytest.approx(50.0, rel=1e-9)  # one beat removes the wiggle exactly
    assert casa(as_tracks({"a": p}, 500.0), mode="opencasa").window_s.iloc[0] == pytest.approx(4 / 500)


def test_2d_track_without_z():
    tab = casa(as_tracks({"a": sinusoid()}, 500.0)).iloc[0]
    assert np.isnan(tab.VCL_3d) and np.isfinite(tab.VCL_2d) and "no z" in tab.casa_status
    bad = casa(as_tracks({"a": sinusoid()}, 500.0), view_axis="x").iloc[0]
    assert "viewed along z" in bad.casa_status


def test_dimensionless_tracks_need_a_scale_for_classes():
    """A simulated track in flagellum lengths and beats: values in L/beat, classes in µm/s."""
    spb = 50
    p = helix(fps=spb, f=1.0, v=0.1, radius=0.02, duration=10.0)  # 0.1 L/beat, r = 0.02 L
    meta = {"units": {"length": "L", "time": "beat"}}
    bare = casa(as_tracks({"s": p}, spb, meta))
    row = bare.iloc[0]
    assert row.window_s == pytest.approx(1.0)  # one beat
    assert row.VSL_3d == pytest.approx(0.1, rel=1e-9) and bare.attrs["units"]["VSL_3d"] == "L/beat"
    assert row.grade_3d is None and "flagellum_length_um and beat_frequency_hz" in row.casa_status
    dim = casa(as_tracks({"s": p}, spb, {**meta, "flagellum_length_um": 45.0, "beat_frequency_hz": 20.0})).iloc[0]
    assert dim.casa_status == "ok"
    # 0.1 L/beat * 45 um * 20 Hz = 90 um/s along the axis; the top view does not progress
    assert dim.grade_3d == "rapid" and dim.grade_2d == "non-progressive" and dim.class_disagree
    slow = casa(as_tracks({"s": p}, spb, {**meta, "flagellum_length_um": 45.0, "beat_frequency_hz": 2.0})).iloc[0]
    assert slow.grade_3d == "slow"  # 9 um/s


def test_grade_and_hyperactivation_thresholds():
    assert [motility_grade(v) for v in [30, 25, 24.9, 5, 4.9, np.nan]] == ["rapid", "rapid", "slow", "slow", "non-progressive", None]
    th = CasaThresholds(rapid_um_s=40)
    assert motility_grade(30, th) == "slow"
    assert is_hyperactivated(150, 0.5, 7) is True
    assert is_hyperactivated(149.9, 0.5, 7) is False
    assert is_hyperactivated(200, 0.51, 9) is False
    assert is_hyperactivated(200, 0.3, 6.9) is False
    assert is_hyperactivated(200, np.nan, 9) is None
    with pytest.raises(ValueError, match="unknown CASA threshold"):
        CasaThresholds.from_any({"rapid": 3})
    with pytest.raises(ValueError, match="progressive_velocity"):
        CasaThresholds(progressive_velocity="VCL")


def test_thresholds_and_progressive_velocity_reach_the_table():
    # a planar wiggle circling slowly: VAP is large, VSL over the whole track is not
    t = np.arange(501) / 250.0
    ang = 2 * np.pi * 0.5 * t
    rad = 40 / (2 * np.pi * 0.5)
    wig = 4 * np.sin(2 * np.pi * 12.5 * t)
    p = np.column_stack([(rad + wig) * np.cos(ang), (rad + wig) * np.sin(ang), np.zeros_like(t)])
    tr = as_tracks({"c": p}, 250.0, {"beat_frequency_hz": 12.5})
    vap = casa(tr).iloc[0]
    vsl = casa(tr, thresholds={"progressive_velocity": "VSL"}).iloc[0]
    assert vap.VAP_3d > 25 and vap.grade_3d == "rapid"
    assert vsl.VSL_3d < 5 and vsl.grade_3d == "non-progressive"
    hyper = casa(tr, thresholds={"hyper_vcl_um_s": 10, "hyper_lin": 1.0, "hyper_alh_um": 1.0}).iloc[0]
    assert hyper.hyperactivated_3d and hyper.hyperactivated_2d and not hyper.class_disagree


def test_bad_arguments_fail_once_clearly():
    tr = as_tracks({"a": helix(100.0)}, 100.0)
    with pytest.raises(ValueError, match="view_axis"):
        casa(tr, view_axis="w")
    with pytest.raises(ValueError, match="mode"):
        casa(tr, mode="fast")
    with pytest.raises(ValueError, match="window_s"):
        casa(tr, window_s=-1)


def test_cli_casa(tmp_path):
    tr = as_tracks({"h": helix(100.0), "short": helix(100.0)[:2]}, 100.0, {"beat_frequency_hz": 10.0})
    path = write_tracks(tr, tmp_path / "tracks.csv")
    runner = CliRunner()
    res = runner.invoke(app, ["casa", str(path), "--format", "json", "--view-axis", "x"])
    assert res.exit_code == 1  # one track had a problem; the other is still reported
    records = json.loads(res.stdout)
    assert [r["track_id"] for r in records] == ["h", "short"]
    assert records[0]["casa_status"] == "ok" and records[1]["VCL_3d"] is None
    ref = casa(tr, view_axis="x").iloc[0]
    assert records[0]["VCL_2d"] == pytest.approx(ref.VCL_2d, rel=1e-12)
    res = runner.invoke(app, ["casa", str(path), "--mode", "opencasa", "--fps", "100", "--view-axis", "0,1,1",
                              "-o", str(tmp_path / "out.csv")])
    assert res.exit_code == 1 and (tmp_path / "out.csv").exists()
    out = pd.read_csv(tmp_path / "out.csv")
    assert out.window_s.iloc[0] == pytest.approx(0.04)
    assert runner.invoke(app, ["casa", str(path), "--view-axis", "1,2"]).exit_code == 2
    assert runner.invoke(app, ["casa", str(tmp_path / "missing.csv")]).exit_code == 2
    table = runner.invoke(app, ["casa", str(path)])
    assert "VCL" in table.stdout and "rapid" in table.stdout
