"""Path-mode features and rules on analytic screw-periodic tracks (no simulator needed)."""
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.classify import MODEL_FEATURES, path_features, rule_mode
from spermtrack.classify._geometry import fit_screw, lowpass_resample
from spermtrack.classify._loops import centre_pass_fraction, local_loops
from spermtrack.classify.synthetic import MODE_EXAMPLES, mode_example_tracks, screw_track

META = {"beat_frequency_hz": 10.0, "units": {"length": "um", "time": "s"}}


def _tracks(*frames):
    return Tracks(pd.concat(frames, ignore_index=True), dict(META))


def _features(mode, **kw):
    return path_features(_tracks(screw_track(**MODE_EXAMPLES[mode], track_id=mode, **kw))).iloc[0]


@pytest.mark.parametrize("fps", [50.0, 500.0])
def test_rules_recover_every_analytic_mode(fps):
    # the rules define the modes on clean tracks (noisy ones are the classifier's job)
    tracks = mode_example_tracks(beats=40, fps=fps, seed=3)
    feats = path_features(tracks)
    assert (feats["feature_status"] == "ok").all()
    assert list(rule_mode(feats)) == list(feats["track_id"])


def test_screw_fit_recovers_analytic_roll_and_advance():
    # helix: radius 0.6, 8 deg per beat, advance 0.05 per beat (flagellum lengths), no wiggle
    tau = np.arange(0, 30, 1 / 24)
    phi = np.deg2rad(8.0) * tau
    p = np.column_stack([0.6 * np.cos(phi), 0.6 * np.sin(phi), 0.05 * tau])
    rot = Rotation.from_euler("xyz", [30, -50, 10], degrees=True)
    screw = fit_screw(rot.apply(p) + [5, 6, 7], 24)
    assert np.rad2deg(screw.rotation) == pytest.approx(8.0, rel=1e-9)
    assert screw.advance == pytest.approx(0.05, rel=1e-9)
    assert abs(screw.axis @ rot.apply([0, 0, 1])) == pytest.approx(1.0, abs=1e-9)
    # the axis passes through the rotated-and-shifted origin
    off = screw.point - np.array([5, 6, 7])
    assert np.linalg.norm(off - (off @ screw.axis) * screw.axis) < 1e-9


def test_feature_values_match_the_construction():
    f = _features("HR", beats=40)
    assert f["roll_deg_per_beat"] == pytest.approx(8.0, rel=1e-4)
    # wiggle amplitude: a_u = 0.05 L = 2.25 um; average path radius 0.6 L
    assert f["screw_wiggle_amplitude"] == pytest.approx(0.05 * 45, rel=0.01)
    assert f["avg_radius_ratio"] == pytest.approx(0.6 / 0.05, rel=0.01)
    assert f["advance_ratio"] == pytest.approx(0.05 / 0.05, rel=0.01)
    assert f["pitch_angle_deg"] == pytest.approx(np.rad2deg(np.arctan2(0.05, 0.6 * np.deg2rad(8))), rel=0.01)
    sr = _features("SR", beats=40)
    assert sr["roll_deg_per_beat"] < 1e-3
    assert sr["path_planarity"] < 1e-6 and sr["wiggle_ellipticity"] < 1e-3
    assert sr["centre_pass_fraction"] == 1.0 and sr["loop_rate"] == 0.0


def _moved(df, rot, offset, dt):
    """The same track (same noise) seen rotated, shifted and started at another time."""
    out = df.copy()
    out[["x", "y", "z"]] = rot.apply(np.array(df[["x", "y", "z"]])) + offset
    q = (rot * Rotation.from_quat(np.array(df[["qw", "qx", "qy", "qz"]]), scalar_first=True)).as_quat(scalar_first=True)
    out[["qw", "qx", "qy", "qz"]] = q
    out["t"] = df["t"] + dt
    return out


def test_rigid_motion_and_time_shift_leave_features_unchanged(rng):
    for mode in MODE_EXAMPLES:
        df = screw_track(**MODE_EXAMPLES[mode], beats=30, noise_um=0.2, seed=7, track_id=mode)
        base = path_features(_tracks(df)).iloc[0]
        moved = path_features(_tracks(_moved(df, Rotation.random(rng=rng), rng.uniform(-500, 500, 3), 123.4))).iloc[0]
        for c in MODEL_FEATURES + ["head_roll_deg_per_beat"]:
            assert moved[c] == pytest.approx(base[c], rel=1e-5, abs=1e-6), (mode, c)


@pytest.mark.parametrize("mode", list(MODE_EXAMPLES))
def test_frame_rate_50_to_500_fps_keeps_mode_and_features(mode):
    rows = [_features(mode, beats=30, fps=fps) for fps in (50.0, 120.0, 500.0)]
    assert len({rule_mode(pd.DataFrame([r])).iloc[0] for r in rows}) == 1
    ref = rows[-1]
    for r in rows[:-1]:
        assert r["roll_deg_per_beat"] == pytest.approx(ref["roll_deg_per_beat"], rel=0.02, abs=0.01)
        assert r["avg_radius_ratio"] == pytest.approx(ref["avg_radius_ratio"], rel=0.05, abs=0.02)
        assert r["loop_rate"] == pytest.approx(ref["loop_rate"], abs=0.1)


def test_length_unit_does_not_matter():
    a = _features("HL", beats=20)
    tr = _tracks(screw_track(**MODE_EXAMPLES["HL"], beats=20, scale_um=45.0e3, track_id="HL"))
    b = path_features(tr).iloc[0]
    for c in MODEL_FEATURES:
        assert b[c] == pytest.approx(a[c], rel=1e-6, abs=1e-9), c


def test_loops_and_star_in_projection():
    s = 24
    tau = np.arange(0, 10, 1 / s)
    # trochoid riding on a big circle: one loop per beat, far from the axis
    phi = np.deg2rad(10) * tau
    big = 10 * np.column_stack([np.cos(phi), np.sin(phi)])
    small = np.column_stack([np.cos(2 * np.pi * tau), np.sin(2 * np.pi * tau)])
    loops = local_loops(big + small, max_gap=36, min_area=0.1, min_radius=0.5)
    assert len(loops) == pytest.approx(9, abs=1)
    # rose / star: strokes through the middle, no loops away from it
    th = np.deg2rad(60) * tau
    r = np.cos(2 * np.pi * tau)
    star = np.column_stack([r * np.cos(th), r * np.sin(th)])
    assert len(local_loops(star, max_gap=36, min_area=0.1, min_radius=0.5)) == 0
    assert centre_pass_fraction(star, s, 0.5) == 1.0
    assert centre_pass_fraction(big + small, s, 0.5) == 0.0


def test_lowpass_resample_is_exact_for_smooth_paths():
    tau = np.arange(0, 20, 1 / 8)
    p = np.column_stack([np.sin(2 * np.pi * tau), np.cos(2 * np.pi * tau), 0.1 * tau])
    tu, pu = lowpass_resample(tau, p, 24)
    assert np.allclose(pu[24:-24, 0], np.sin(2 * np.pi * tu[24:-24]), atol=5e-3)


def test_unusable_tracks_get_reasons_and_are_kept():
    ok = screw_track(**MODE_EXAMPLES["TR"], beats=30, track_id="ok")
    short = screw_track(**MODE_EXAMPLES["TR"], beats=2, track_id="short")
    coarse = screw_track(**MODE_EXAMPLES["TR"], beats=30, fps=25.0, track_id="coarse")
    flat = screw_track(**MODE_EXAMPLES["TR"], beats=30, track_id="flat").drop(columns="z")
    feats = path_features(Tracks(pd.concat([ok, short, coarse, flat], ignore_index=True), dict(META)))
    status = dict(zip(feats["track_id"], feats["feature_status"]))
    assert status["ok"] == "ok"
    assert status["short"].startswith("too short")
    assert status["coarse"].startswith("sampled too coarsely")
    assert dict(zip(feats["track_id"], rule_mode(feats)))["short"] == "unclassified"
    assert len(feats) == 4


def test_estimated_beat_frequency_when_sidecar_has_none():
    df = screw_track(**MODE_EXAMPLES["SR"], beats=40, beat_hz=11.0, track_id="a")
    feats = path_features(Tracks(df, {"units": {"length": "um", "time": "s"}}))
    assert feats["beat_frequency_source"].iloc[0] == "estimated"
    assert feats["beat_frequency_hz"].iloc[0] == pytest.approx(11.0, rel=0.03)
    assert rule_mode(feats).iloc[0] == "SR"


def test_head_roll_from_orientation():
    f = _features("TR", beats=20)
    assert f["head_roll_deg_per_beat"] == pytest.approx(5.0, rel=1e-3)


def test_rows_with_missing_positions_are_left_out_and_reported():
    df = screw_track(**MODE_EXAMPLES["HL"], beats=30, track_id="gappy")
    df.loc[[10, 11, 200], "x"] = np.nan
    feats = path_features(_tracks(df))
    assert feats["feature_status"].iloc[0] == "ok; 3 rows with missing t/x/y/z left out"
    assert rule_mode(feats).iloc[0] == "HL"


def test_per_track_beat_frequency():
    a = screw_track(**MODE_EXAMPLES["TR"], beats=30, beat_hz=10.0, track_id="a")
    b = screw_track(**MODE_EXAMPLES["TR"], beats=30, beat_hz=20.0, fps=200.0, track_id="b")
    feats = path_features(Tracks(pd.concat([a, b], ignore_index=True), {}), beat_frequency={"a": 10.0, "b": 20.0})
    assert list(feats["beat_frequency_source"]) == ["meta", "meta"]
    assert np.allclose(feats["roll_deg_per_beat"], 5.0, rtol=1e-3)


def test_beat_frequency_estimated_from_body_frame_velocity_with_orientation():
    # the analytic head frame turns with the path, so the body-frame velocity is beat-periodic
    df = screw_track(**MODE_EXAMPLES["HL"], beats=40, beat_hz=9.0, fps=90.0, noise_um=0.05, seed=2, track_id="a")
    feats = path_features(Tracks(df, {}))
    assert feats["beat_frequency_hz"].iloc[0] == pytest.approx(9.0, rel=1e-3)


def test_uniform_helix_has_no_beat_frequency():
    tau = np.arange(0, 20, 0.02)
    df = pd.DataFrame({"track_id": "h", "t": tau, "x": np.cos(tau), "y": np.sin(tau), "z": 0.3 * tau})
    feats = path_features(Tracks(df, {}))
    assert feats["feature_status"].iloc[0].startswith("no beat frequency")
