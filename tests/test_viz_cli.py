"""`spermtrack view`: a thin layer over log_tracks, with the output contract's exit codes."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from spermtrack.cli import app
from spermtrack.io import write_tracks
from spermtrack.viz import read_rrd

from _viz_helpers import two_tracks

runner = CliRunner()


def _file(tmp_path):
    tracks, truth = two_tracks(300)
    path = tmp_path / "cells.csv"
    write_tracks(tracks, path)
    return path, tracks


def test_view_writes_a_recording_and_reports_per_track(tmp_path):
    path, tracks = _file(tmp_path)
    out = tmp_path / "cells.rrd"
    res = runner.invoke(app, ["view", str(path), "--rrd", str(out), "--format", "json", "--no-observables"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout)
    assert [r["track_id"] for r in report] == ["cell 2/b", "cell1"]
    assert all(r["viz_status"] == "ok" for r in report)
    rec = read_rrd(out)
    assert len(rec["/world/cell1/head"]) == 300 and len(rec["/world/cell\\ 2\\/b/head"]) == 150
    np.testing.assert_allclose(np.stack(rec["/world/cell1/head"]["Points3D:positions"])[:, 0],
                               tracks.positions(tracks.track("cell1")), rtol=2e-6, atol=2e-5)
    # CASA is computed by spermtrack.casa and drawn as levels
    assert "/plots/speed/cell1/VCL_3d" in rec and "/world/cell1/average_path" in rec


def test_view_subset_of_tracks(tmp_path):
    path, _ = _file(tmp_path)
    out = tmp_path / "one.rrd"
    res = runner.invoke(app, ["view", str(path), "--rrd", str(out), "--tracks", "cell1", "--no-casa", "--no-observables"])
    assert res.exit_code == 0, res.output
    rec = read_rrd(out)
    assert "/world/cell1/head" in rec and not any("cell\\ 2" in k for k in rec)
    assert not any(k.startswith("/plots/speed/cell1/VCL") for k in rec)


def test_view_bad_arguments_exit_2(tmp_path):
    path, _ = _file(tmp_path)
    res = runner.invoke(app, ["view", str(path), "--rrd", str(tmp_path / "x.mp4")])
    assert res.exit_code == 2 and "suffix must be .rrd" in res.output
    res = runner.invoke(app, ["view", str(path), "--rrd", str(tmp_path / "x.rrd"), "--tracks", "cell1,nope"])
    assert res.exit_code == 2 and "no track(s) nope" in res.output
    res = runner.invoke(app, ["view", str(tmp_path / "missing.csv"), "--rrd", str(tmp_path / "x.rrd")])
    assert res.exit_code == 2


def test_simulate_writes_recording_and_movie(tmp_path):
    import cv2

    rrd, mp4 = tmp_path / "s.rrd", tmp_path / "s.mp4"
    res = runner.invoke(app, ["simulate", "--B", "0.2", "--beats", "1", "--samples-per-beat", "20", "--length-um", "45",
                              "--beat-frequency", "20", "--rrd", str(rrd), "--movie", str(mp4), "--format", "json"])
    assert res.exit_code == 0, res.output
    rec = read_rrd(rrd)
    assert len(rec["/world/sim/flagellum"]) == 21 and len(rec["/body/sim/flagellum"]) == 21
    assert "/world/sim/head_surface" in rec and "/sphere/sim/precession_axis" in rec
    cap = cv2.VideoCapture(str(mp4))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 21


def test_simulate_refuses_bad_output_names_before_simulating(tmp_path):
    res = runner.invoke(app, ["simulate", "--rrd", str(tmp_path / "s.mp4")])
    assert res.exit_code == 2 and "--rrd must name a .rrd file" in res.output
    res = runner.invoke(app, ["simulate", "--movie", str(tmp_path / "s.avi")])
    assert res.exit_code == 2 and "--movie must name a .mp4 file" in res.output


def test_view_draws_the_estimated_precession_axis_of_a_simulated_cell(tmp_path):
    import sim

    from spermtrack import Tracks

    res = sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.5))
    df, meta = res.track_table(beats=12, samples_per_beat=25, length_um=45.0, beat_hz=20.0)
    path = tmp_path / "simcell.csv"
    write_tracks(Tracks(df, meta), path)
    out = tmp_path / "simcell.rrd"
    result = runner.invoke(app, ["view", str(path), "--rrd", str(out), "--no-casa"])
    assert result.exit_code == 0, result.output
    rec = read_rrd(out)
    v = rec["/sphere/sim/precession_axis"].attrs["static"]["Arrows3D:vectors"][0]
    exact = np.asarray(meta["simulation"]["exact_track_units"]["precession_axis"])
    angle = np.degrees(np.arccos(abs(v @ exact) / np.linalg.norm(v)))
    assert angle < 0.5  # the estimator's axis, drawn, agrees with the screw axis
    psi3 = rec["/plots/psi/sim/psi3_mean"]["Scalars:scalars"].iloc[0][0]
    assert psi3 == pytest.approx(meta["simulation"]["exact_track_units"]["psi3_deg"], abs=0.1)
