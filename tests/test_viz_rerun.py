"""Rerun recordings: written with send_columns, read back and checked against the input tracks."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.viz import log_tracks, read_rrd, rrd_summary
from spermtrack.viz.rerun_log import entity_part

from _viz_helpers import HEAD, TILT_DEG, analytic_speed, observables_for, spinning_top, two_tracks

F32 = dict(rtol=2e-6, atol=2e-5)  # rerun stores float32


def _stack(series) -> np.ndarray:
    return np.stack([np.asarray(v) for v in series])


@pytest.fixture
def recording(tmp_path):
    tracks, truth = two_tracks()
    obs = observables_for(truth)
    casa = pd.DataFrame([{"track_id": "cell1", "VCL_3d": 70.5, "VCL_2d": 61.0, "VAP_3d": 40.0, "VSL_3d": 30.0,
                          "LIN_3d": 0.43, "LIN_2d": 0.38, "STR_3d": np.nan}])
    path = tmp_path / "rec.rrd"
    report = log_tracks(tracks, path, obs, casa, arrow_length=2.5)
    return tracks, truth, path, report, read_rrd(path)


def test_entities_and_row_counts(recording):
    tracks, truth, path, report, rec = recording
    assert list(report["viz_status"]) == ["ok", "ok"]
    for tid, rows in tracks:
        ep = entity_part(tid)
        n = len(rows)
        for entity in ("world/{}/head", "world/{}/frame", "sphere/{}/tips", "plots/psi/{}/psi1",
                       "plots/psi/{}/psi2", "plots/psi/{}/psi3", "plots/speed/{}/speed"):
            df = rec["/" + entity.format(ep)]
            assert len(df) == n, entity
            np.testing.assert_allclose(df["time"], rows["t"], atol=1e-9)  # ns resolution
            np.testing.assert_array_equal(df["sample"], np.arange(n))
        for entity in ("world/{}/path", "sphere/{}/orbit_xi1", "sphere/{}/orbit_xi3", "sphere/{}/precession_axis",
                       "summary/{}"):
            assert "/" + entity.format(ep) in rec
    assert "/sphere/grid" in rec
    # escaped ids: one entity part, not a sub-path
    assert "/world/cell\\ 2\\/b/head" in rec
    summary = rrd_summary(path)
    assert summary.loc[summary.entity == "/world/cell1/frame", "rows"].sum() == 400


def test_positions_and_body_frame_match_input(recording):
    tracks, truth, path, report, rec = recording
    for tid, rows in tracks:
        ep = entity_part(tid)
        pos = Tracks.positions(rows)
        np.testing.assert_allclose(_stack(rec[f"/world/{ep}/head"]["Points3D:positions"])[:, 0], pos, **F32)
        m = truth[tid][0].as_matrix()
        frame = rec[f"/world/{ep}/frame"]
        vec = _stack(frame["Arrows3D:vectors"]) / 2.5  # (n, 3 arrows, 3)
        for j in range(3):
            np.testing.assert_allclose(vec[:, j], m[:, :, j], atol=1e-6)  # arrow j = director xi_j
        np.testing.assert_allclose(_stack(frame["Arrows3D:origins"])[:, 0], pos, **F32)
        tips = _stack(rec[f"/sphere/{ep}/tips"]["Points3D:positions"])
        np.testing.assert_allclose(np.linalg.norm(tips, axis=-1), 1.0, atol=1e-6)
        orbit = rec[f"/sphere/{ep}/orbit_xi3"].attrs["static"]["LineStrips3D:strips"][0]
        np.testing.assert_allclose(orbit, m[:, :, 2], atol=1e-6)


def test_head_path_is_complete_and_coloured_by_time(recording):
    tracks, truth, path, report, rec = recording
    rows = tracks.track("cell1")
    static = rec["/world/cell1/path"].attrs["static"]
    strips = static["LineStrips3D:strips"]
    pts = np.concatenate([s[:-1] for s in strips] + [strips[-1][-1:]])  # consecutive strips share an end point
    np.testing.assert_allclose(pts, Tracks.positions(rows), **F32)
    colours = static["LineStrips3D:colors"]  # packed RGBA, one per strip
    assert len(colours) == len(strips) and len(set(colours.tolist())) > len(strips) // 2


def test_psi_series_equal_the_tilt_and_invariant_under_rigid_rotation(tmp_path, recording):
    tracks, truth, path, report, rec = recording
    for tid in truth:
        ep = entity_part(tid)
        np.testing.assert_allclose(_stack(rec[f"/plots/psi/{ep}/psi3"]["Scalars:scalars"]).ravel(), TILT_DEG, atol=1e-4)
        np.testing.assert_allclose(_stack(rec[f"/plots/psi/{ep}/psi1"]["Scalars:scalars"]).ravel(), 90.0, atol=1e-4)
        np.testing.assert_allclose(_stack(rec[f"/plots/psi/{ep}/psi2"]["Scalars:scalars"]).ravel(), 90 - TILT_DEG, atol=1e-4)
        assert rec[f"/plots/psi/{ep}/psi3_mean"]["Scalars:scalars"].iloc[0][0] == pytest.approx(TILT_DEG)
    # rotate the whole cell1 track (positions, orientation, axis): psi and speed are unchanged
    Q = Rotation.from_rotvec([0.3, -1.1, 0.7])
    df, rot, axis = spinning_top()
    pos = Q.apply(np.array(df[["x", "y", "z"]]))
    from spermtrack.orientation import rotation_columns

    turned = pd.concat([pd.DataFrame({"track_id": "cell1", "t": df.t, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}),
                        rotation_columns(Q * rot)], axis=1)
    n = Q.apply(axis)
    obs = pd.DataFrame([{"track_id": "cell1", "nx": n[0], "ny": n[1], "nz": n[2]}])
    log_tracks(Tracks(turned, {"fps": 100.0}), tmp_path / "turned.rrd", obs)
    again = read_rrd(tmp_path / "turned.rrd")
    for name in ("psi/cell1/psi1", "psi/cell1/psi2", "psi/cell1/psi3", "speed/cell1/speed"):
        np.testing.assert_allclose(_stack(again[f"/plots/{name}"]["Scalars:scalars"]),
                                   _stack(rec[f"/plots/{name}"]["Scalars:scalars"]), atol=2e-4, err_msg=name)


def test_speed_is_the_analytic_helix_speed(recording):
    tracks, truth, path, report, rec = recording
    speed = _stack(rec["/plots/speed/cell1/speed"]["Scalars:scalars"]).ravel()
    # central differences: relative error (w h)^2 / 6 in the circular part, ~1e-3 at 100 fps
    np.testing.assert_allclose(speed[1:-1], analytic_speed(), rtol=2e-3)


def test_precession_axis_and_casa_levels(recording):
    tracks, truth, path, report, rec = recording
    arrow = rec["/sphere/cell1/precession_axis"].attrs["static"]
    v = arrow["Arrows3D:vectors"][0]
    np.testing.assert_allclose(v / np.linalg.norm(v), truth["cell1"][1], atol=1e-6)
    circles = rec["/sphere/cell1/psi_circles"].attrs["static"]["LineStrips3D:strips"]
    angles = [np.degrees(np.arccos(np.clip(c @ truth["cell1"][1], -1, 1))) for c in circles]
    np.testing.assert_allclose([a.mean() for a in angles], [90, 90 - TILT_DEG, TILT_DEG], atol=1e-4)
    t = tracks.track("cell1")["t"]
    for name, value in (("speed/cell1/VCL_3d", 70.5), ("speed/cell1/VCL_2d", 61.0), ("speed/cell1/VAP_3d", 40.0),
                        ("casa/cell1/LIN_3d", 0.43), ("casa/cell1/LIN_2d", 0.38)):
        df = rec[f"/plots/{name}"]
        np.testing.assert_allclose(_stack(df["Scalars:scalars"]).ravel(), value, rtol=1e-12)
        np.testing.assert_allclose(df["time"], [t.iloc[0], t.iloc[-1]])
    assert "/plots/casa/cell1/STR_3d" not in rec  # NaN values are not drawn
    assert not any(k.startswith("/plots/speed/cell\\ 2") and "VCL" in k for k in rec)  # no CASA row: no levels
    text = rec["/summary/cell1"].attrs["static"]["TextDocument:text"][0]
    assert "| VCL_3d | 70.5 |" in text and "| psi3_deg | 35 |" in text


def test_blueprint_is_stored(recording):
    import rerun.chunk as rrc

    _, _, path, _, _ = recording
    reader = rrc.RrdReader(str(path))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def test_bad_rows_are_reported_not_dropped_silently(tmp_path):
    df, rot, axis = spinning_top(200)
    df.loc[[10, 11, 50], "x"] = np.nan
    df.loc[[100], ["qw", "qx", "qy", "qz"]] = np.nan
    only_e3 = spinning_top(100, track_id="e3only")[0]
    m = Rotation.from_quat(only_e3[["qw", "qx", "qy", "qz"]].to_numpy(), scalar_first=True).as_matrix()
    only_e3 = only_e3.drop(columns=["qw", "qx", "qy", "qz"]).assign(e3x=m[:, 0, 2], e3y=m[:, 1, 2], e3z=m[:, 2, 2])
    tracks = Tracks(pd.concat([df, only_e3], ignore_index=True), {"fps": 100.0})
    obs = pd.DataFrame([{"track_id": t, "nx": 0.0, "ny": 0.0, "nz": 1.0} for t in ("cell1", "e3only")])
    report = log_tracks(tracks, tmp_path / "bad.rrd", obs).set_index("track_id")
    status = report.loc["cell1", "viz_status"]
    assert "3 rows with non-finite t or position not drawn (rows 10-11,50)" in status
    assert "1 drawn row(s) without orientation" in status
    assert report.loc["cell1", "n_drawn"] == 197 and report.loc["cell1", "n_oriented"] == 196
    rec = read_rrd(tmp_path / "bad.rrd")
    head = rec["/world/cell1/head"]
    assert len(head) == 197 and not set(head["sample"]) & {10, 11, 50}
    assert len(rec["/world/cell1/frame"]) == 196
    # only xi3 known: one arrow per row, only psi3
    frame = _stack(rec["/world/e3only/frame"]["Arrows3D:vectors"])
    assert frame.shape == (100, 1, 3)
    assert "/plots/psi/e3only/psi3" in rec and "/plots/psi/e3only/psi1" not in rec
    np.testing.assert_allclose(_stack(rec["/plots/psi/e3only/psi3"]["Scalars:scalars"]).ravel(), TILT_DEG, atol=1e-4)


def test_one_failing_track_does_not_stop_the_others(tmp_path):
    tracks, truth = two_tracks(100)
    bad = {"cell1": np.zeros((3, 5, 3))}  # wrong number of rows
    report = log_tracks(tracks, tmp_path / "r.rrd", centreline=bad).set_index("track_id")
    assert report.loc["cell1", "viz_status"].startswith("failed: ValueError: centreline for track cell1")
    assert report.loc["cell 2/b", "viz_status"] == "ok"
    assert "/world/cell\\ 2\\/b/head" in read_rrd(tmp_path / "r.rrd")


def test_unknown_track_ids_are_refused(tmp_path):
    tracks, _ = two_tracks(50)
    with pytest.raises(ValueError, match="track ids not in the table: nope"):
        log_tracks(tracks, tmp_path / "x.rrd", track_ids=["cell1", "nope"])
    report = log_tracks(tracks, tmp_path / "x.rrd", track_ids=["cell1"])
    assert list(report.track_id) == ["cell1"]
    assert not any("cell\\ 2" in k for k in read_rrd(tmp_path / "x.rrd"))


def test_flagellum_and_head_in_lab_and_body_frames(tmp_path):
    df, rot, axis = spinning_top(60)
    pos = df[["x", "y", "z"]].to_numpy()
    s = np.linspace(0, 45.0, 30)
    phase = 2 * np.pi * df["t"].to_numpy()[:, None]
    body = np.stack([9 * np.cos(0.14 * s - phase), -4 * np.sin(0.14 * s - phase), HEAD[2] + s + 0 * phase], axis=-1)
    lab = pos[:, None, :] + np.einsum("nij,npj->npi", rot.as_matrix(), body)
    report = log_tracks(Tracks(df, {"fps": 100.0}), tmp_path / "sim.rrd", centreline={"cell1": lab}, head_semi_axes=HEAD)
    assert report.viz_status.iloc[0] == "ok"
    rec = read_rrd(tmp_path / "sim.rrd")
    fl = rec["/world/cell1/flagellum"]["LineStrips3D:strips"]
    assert len(fl) == 60
    np.testing.assert_allclose(fl.iloc[7][0], lab[7], **F32)
    np.testing.assert_allclose(rec["/body/cell1/flagellum"]["LineStrips3D:strips"].iloc[7][0], body[7], atol=1e-4)
    surf = rec["/world/cell1/head_surface"]
    np.testing.assert_allclose(_stack(surf["Ellipsoids3D:centers"])[:, 0], pos, **F32)
    q = _stack(surf["Ellipsoids3D:quaternions"])[:, 0]  # xyzw
    assert np.allclose(np.abs(np.einsum("ij,ij->i", q, rot.as_quat())), 1.0, atol=1e-6)
    np.testing.assert_allclose(rec["/body/cell1/head"].attrs["static"]["Ellipsoids3D:half_sizes"][0], HEAD)
    # comoving frame: lab axes, origin at the head
    np.testing.assert_allclose(rec["/comoving/cell1/flagellum"]["LineStrips3D:strips"].iloc[7][0], lab[7] - pos[7],
                               atol=1e-4)
    np.testing.assert_allclose(_stack(rec["/comoving/cell1/frame"]["Arrows3D:vectors"])[7, 2], rot[7].as_matrix()[:, 2]
                               * 5.0, atol=1e-5)  # default arrow: 5 um


def test_dimensionless_tracks_use_a_beats_timeline(tmp_path):
    df, _, _ = spinning_top(50)
    log_tracks(Tracks(df, {"fps": 100.0, "units": {"length": "L", "time": "beat"}}), tmp_path / "b.rrd")
    head = read_rrd(tmp_path / "b.rrd")["/world/cell1/head"]
    assert "beats" in head.columns and "time" not in head.columns


def test_2d_tracks_are_drawn_in_the_focal_plane(tmp_path):
    df, _, _ = spinning_top(80)
    flat = df[["track_id", "t", "x", "y"]].assign(z=np.nan)
    report = log_tracks(Tracks(flat, {"fps": 100.0}), tmp_path / "2d.rrd")
    assert report.viz_status.iloc[0] == "ok; 2D track: drawn in the z = 0 plane"
    head = _stack(read_rrd(tmp_path / "2d.rrd")["/world/cell1/head"]["Points3D:positions"])[:, 0]
    np.testing.assert_allclose(head[:, :2], df[["x", "y"]].to_numpy(), **F32)
    assert (head[:, 2] == 0).all()


def test_missing_precession_axis_is_explained(tmp_path):
    df, _, _ = spinning_top(80)
    obs = pd.DataFrame([{"track_id": "cell1", "status": "too short: fewer than one rotation", "nx": np.nan,
                         "ny": np.nan, "nz": np.nan}])
    report = log_tracks(Tracks(df, {"fps": 100.0}), tmp_path / "n.rrd", obs)
    assert report.viz_status.iloc[0] == "ok; no precession axis to draw (too short: fewer than one rotation)"
    assert "/sphere/cell1/precession_axis" not in read_rrd(tmp_path / "n.rrd")


def test_rerun_itself_verifies_the_recording(recording):
    """`rerun rrd verify`: the viewer's own loader reads every archetype of the file."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if exe is None:
        pytest.skip("the rerun command-line tool is not installed")
    _, _, path, _, _ = recording
    res = subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "verified without error" in res.stdout + res.stderr


def test_path_modes_label_the_paths(tmp_path):
    tracks, _ = two_tracks(60)
    modes = pd.DataFrame([{"track_id": "cell1", "mode": "HR", "mode_confidence": 0.87, "mode_status": "ok",
                           "path_roll_deg_per_beat": 12.0}])
    log_tracks(tracks, tmp_path / "m.rrd", modes=modes)
    rec = read_rrd(tmp_path / "m.rrd")
    label = rec["/world/cell1/label"].attrs["static"]
    assert label["Points3D:labels"] == ["cell1: HR (87%)"]
    np.testing.assert_allclose(label["Points3D:positions"][0], Tracks.positions(tracks.track("cell1"))[0], **F32)
    text = rec["/summary/cell1"].attrs["static"]["TextDocument:text"][0]
    assert "## path mode" in text and "| mode | HR |" in text and "path_roll" not in text
    assert "/world/cell\\ 2\\/b/label" not in rec  # no mode row: no label
