"""Observables on analytic screw motions with exactly known psi, periods and helix."""
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.observables import COLUMNS, estimate, estimate_track
from spermtrack.orientation import QUAT_COLUMNS, rotation_columns

from _observables_helpers import Screw, tracks_of

CONTRACT_COLUMNS = (
    "track_id, status, orientation, n_samples, duration, fps, beat_frequency_hz, beat_frequency_source, "
    "n_rotations, nx, ny, nz").split(", ")


def test_columns_follow_contract():
    psi = [f"{p}{s}" for p in ("psi1_deg", "psi2_deg", "psi3_deg") for s in ("", "_se", "_lo", "_hi")]
    path = ["dT_rot_beats", "dT_rot_s", "dT_tra_beats", "dT_tra_s", "gamma_deg", "helix_radius",
            "average_path_radius", "wiggle_amplitude", "pitch", "progressive_speed", "kappa_swim",
            "path_torsion"]
    expected = CONTRACT_COLUMNS + psi + ["cov_psi1_psi2", "cov_psi1_psi3", "cov_psi2_psi3"] + \
        [f"{p}{s}" for p in path for s in ("", "_se")]
    assert COLUMNS == expected
    df = estimate(tracks_of([Screw().table(beats=12)]), n_boot=20)
    assert list(df.columns) == expected
    assert df.attrs["units"]["helix_radius"] == "um" and df.attrs["units"]["progressive_speed"] == "um/s"
    assert df.attrs["units"]["psi1_deg"] == "deg" and df.attrs["units"]["cov_psi1_psi2"] == "deg^2"


SCREWS = {
    "moderate": Screw(),
    "slow roll": Screw(theta_deg=-25.0, tilt=(2.6, -0.5, 0.4), wobble=(0.3, 0.05)),
    "fast roll >180/beat": Screw(theta_deg=250.0, c0=(4.0, 0, 0.5), v=5.0),
    "near-symmetric": Screw(tilt=(0.0, 2.85, 0.0), wobble=(0.2, 0.0)),
}


@pytest.mark.parametrize("name", list(SCREWS))
def test_noise_free_exact(name):
    """Acceptance: noise-free, >= 3 rotations: psi within 0.05 deg; helix radius and pitch within 1 %."""
    sc = SCREWS[name]
    ex = sc.exact()
    beats = 3.2 * ex["dT_rot_beats"] if ex["dT_rot_beats"] > 4 else 12
    r = estimate(tracks_of([sc.table(fps=400, beats=beats)]), n_boot=20).iloc[0]
    assert r["status"] == "ok"
    for k in ("psi1_deg", "psi2_deg", "psi3_deg"):
        assert abs(r[k] - ex[k]) < 0.05, (k, r[k], ex[k])
    assert r["psi3_deg"] < 90
    for k in ("helix_radius", "pitch", "progressive_speed", "dT_rot_beats", "dT_tra_beats", "average_path_radius"):
        assert r[k] == pytest.approx(ex[k], rel=0.01), k
    assert r["wiggle_amplitude"] == pytest.approx(ex["wiggle_amplitude"], rel=0.02)
    assert r["gamma_deg"] < 0.05
    n = r[["nx", "ny", "nz"]].to_numpy(float)
    assert np.degrees(np.arccos(min(1.0, n @ ex["n"]))) < 0.01  # along the progressive direction
    assert r["dT_rot_s"] == pytest.approx(ex["dT_rot_beats"] / sc.beat_hz, rel=0.01)
    assert r["n_rotations"] >= 3


def test_psi_coverage_noisy():
    """Acceptance: sigma_orient 3 deg, sigma_pos 0.2 um, 50 fps, 5 rotations: 90 % intervals cover 85-95 %."""
    sc = Screw()
    ex = sc.exact()
    rng = np.random.default_rng(1)
    frames = [sc.table(fps=50, beats=5 * ex["dT_rot_beats"], track_id=f"t{i:03d}", noise_pos=0.2,
                       noise_orient_deg=3.0, rng=rng) for i in range(200)]
    df = estimate(tracks_of(frames))
    assert (df["status"] == "ok").all()
    for k in ("psi1_deg", "psi2_deg", "psi3_deg"):
        cover = ((df[k + "_lo"] <= ex[k]) & (df[k + "_hi"] >= ex[k])).mean()
        assert 0.85 <= cover <= 0.95, (k, cover)
        err = df[k] - ex[k]
        assert abs(err.mean()) < 3 * err.std() / np.sqrt(len(err)) + 0.02  # no bias beyond 0.02 deg
        assert df[k + "_se"].mean() == pytest.approx(err.std(), rel=0.2)
    # the path estimates are unbiased within their spread, and their standard errors match it
    for k in ("pitch", "progressive_speed", "dT_rot_beats", "dT_tra_beats", "average_path_radius"):
        err = df[k] - ex[k]
        assert abs(err.mean()) < 4 * err.std() / np.sqrt(len(err)) + 1e-3 * ex[k], k
        assert df[k + "_se"].mean() == pytest.approx(err.std(), rel=0.3), k


def _transform(df, Q: Rotation, shift, dt=0.0):
    out = df.copy()
    out[["x", "y", "z"]] = Q.apply(np.array(df[["x", "y", "z"]], dtype=float)) + shift
    rot = Q * Rotation.from_quat(np.array(df[QUAT_COLUMNS], dtype=float), scalar_first=True)
    out[QUAT_COLUMNS] = rotation_columns(rot).to_numpy()
    out["t"] = df["t"] + dt
    return out


INVARIANT = ["psi1_deg", "psi2_deg", "psi3_deg", "dT_rot_beats", "dT_tra_beats", "helix_radius",
             "average_path_radius", "wiggle_amplitude", "pitch", "progressive_speed", "gamma_deg", "kappa_swim"]


def test_rigid_motion_and_time_shift_invariance():
    sc = Screw()
    rng = np.random.default_rng(3)
    base = sc.table(fps=100, beats=30, noise_pos=0.1, noise_orient_deg=1.0, rng=rng)
    Q = Rotation.from_rotvec([0.7, -1.2, 2.0])
    moved = _transform(base, Q, np.array([100.0, -50.0, 20.0]), dt=1234.5)
    a = estimate(tracks_of([base]), n_boot=50).iloc[0]
    b = estimate(tracks_of([moved]), n_boot=50).iloc[0]
    for k in INVARIANT:
        assert b[k] == pytest.approx(a[k], rel=1e-6, abs=1e-6, nan_ok=True), k
    for k in ("psi1_deg_se", "helix_radius_se"):
        assert b[k] == pytest.approx(a[k], rel=1e-6), k
    na, nb = a[["nx", "ny", "nz"]].to_numpy(float), b[["nx", "ny", "nz"]].to_numpy(float)
    np.testing.assert_allclose(nb, Q.apply(na), atol=1e-9)


_BASE = Screw().table(fps=80, beats=24)
_BASE_OBS = estimate(tracks_of([_BASE]), n_boot=0).iloc[0]


@settings(max_examples=12, deadline=None)
@given(rv=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       shift=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3), dt=st.floats(-1e4, 1e4))
def test_invariance_property(rv, shift, dt):
    """Any rigid motion and time shift of a whole track leaves every scalar observable unchanged."""
    moved = _transform(_BASE, Rotation.from_rotvec(rv), np.asarray(shift), dt=dt)
    b = estimate(tracks_of([moved]), n_boot=0).iloc[0]
    assert b["status"] == "ok"
    for k in INVARIANT:
        assert b[k] == pytest.approx(_BASE_OBS[k], rel=1e-6, abs=1e-6, nan_ok=True), k


@pytest.mark.parametrize("fps,start_beat", [(150.0, 0.0), (77.0, 0.37), (400.0, 0.81)])
def test_resampling_and_start_phase(fps, start_beat):
    """Same motion sampled at another rate or from another beat phase: same estimates."""
    sc = Screw()
    ex = sc.exact()
    df = sc.table(fps=fps, beats=30, t0=start_beat / sc.beat_hz)
    r = estimate(tracks_of([df]), n_boot=20).iloc[0]
    assert r["status"] == "ok"
    # 77 fps is 7.7 samples per beat: bins span ~1/8 beat, the stated limit is 0.1 deg and 2 %
    tol_psi = 0.05 if float(fps / sc.beat_hz).is_integer() else 0.1
    for k in ("psi1_deg", "psi2_deg", "psi3_deg"):
        assert abs(r[k] - ex[k]) < tol_psi, k
    for k in ("helix_radius", "pitch", "progressive_speed", "dT_rot_beats"):
        assert r[k] == pytest.approx(ex[k], rel=0.02), k


def test_batch_and_seed_independence():
    sc = Screw()
    rng = np.random.default_rng(5)
    frames = [sc.table(fps=100, beats=25, track_id=f"c{i}", noise_pos=0.2, noise_orient_deg=2, rng=rng)
              for i in range(3)]
    together = estimate(tracks_of(frames), n_boot=40, seed=2)
    alone = estimate(tracks_of([frames[1]]), n_boot=40, seed=2).iloc[0]
    row = together.set_index("track_id").loc["c1"]
    for k in ("psi1_deg", "psi1_deg_se", "psi1_deg_lo", "pitch_se"):
        assert row[k] == pytest.approx(alone[k], rel=1e-12), k
    other = estimate(tracks_of([frames[1]]), n_boot=40, seed=3).iloc[0]
    assert other["psi1_deg_se"] != alone["psi1_deg_se"]
    assert other["psi1_deg"] == alone["psi1_deg"]


def test_parallel_workers_match_serial():
    sc = Screw()
    frames = [sc.table(fps=100, beats=20, track_id=f"c{i}", noise_orient_deg=1, rng=np.random.default_rng(i))
              for i in range(6)]
    a = estimate(tracks_of(frames), n_boot=20, batch_size=2)
    b = estimate(tracks_of(frames), n_boot=20, batch_size=2, n_jobs=2)
    pd.testing.assert_frame_equal(a, b)


def test_e3_only_gives_psi3():
    sc = Screw()
    ex = sc.exact()
    r = estimate(tracks_of([sc.table(fps=200, beats=30, orientation="e3")]), n_boot=20).iloc[0]
    assert r["orientation"] == "e3" and "only e3" in r["status"]
    assert np.isnan(r["psi1_deg"]) and np.isnan(r["psi2_deg"])
    assert abs(r["psi3_deg"] - ex["psi3_deg"]) < 0.05
    assert r["dT_rot_beats"] == pytest.approx(ex["dT_rot_beats"], rel=1e-3)


def test_no_orientation_path_only():
    sc = Screw()
    ex = sc.exact()
    r = estimate(tracks_of([sc.table(fps=200, beats=30, orientation="none")]), n_boot=20).iloc[0]
    assert r["orientation"] == "none" and "no orientation" in r["status"]
    assert np.isnan(r["psi3_deg"]) and np.isnan(r["nx"])
    for k in ("helix_radius", "pitch", "progressive_speed", "dT_tra_beats"):
        assert r[k] == pytest.approx(ex[k], rel=0.01), k


def test_beat_frequency_estimated_when_unknown():
    sc = Screw(beat_hz=13.7)
    ex = sc.exact()
    df = sc.table(fps=137.0 * 1.5, beats=40, noise_pos=0.1, noise_orient_deg=1, rng=np.random.default_rng(2))
    tr = Tracks(df, {"units": {"length": "um", "time": "s"}})
    r = estimate(tr, n_boot=20).iloc[0]
    assert r["beat_frequency_source"] == "estimated"
    assert r["beat_frequency_hz"] == pytest.approx(13.7, rel=2e-3)
    assert abs(r["psi1_deg"] - ex["psi1_deg"]) < 0.5
    given = estimate(tr, beat_frequency=13.7, n_boot=20).iloc[0]
    assert given["beat_frequency_source"] == "meta" and given["beat_frequency_hz"] == 13.7


def test_bad_tracks_get_status_and_do_not_stop_others():
    sc = Screw()
    good = sc.table(fps=100, beats=30, track_id="good")
    short = sc.table(fps=100, beats=30, track_id="short").iloc[:10]
    gap = sc.table(fps=100, beats=30, track_id="gap").drop(index=range(100, 120))
    nan = sc.table(fps=100, beats=30, track_id="nan")
    nan.loc[50:52, "x"] = np.nan
    brief = Screw(theta_deg=10.0).table(fps=100, beats=20, track_id="brief")   # 0.56 rotation
    planar = Screw(theta_deg=0.0).table(fps=100, beats=20, track_id="planar")
    sparse = Screw(beat_hz=40.0).table(fps=100, beats=60, track_id="sparse")  # 2.5 samples per beat
    df = estimate(tracks_of([good, short, gap, nan, sparse, brief, planar]), n_boot=20,
                  beat_frequency={"sparse": 40.0, "good": 10, "short": 10, "gap": 10, "nan": 10, "brief": 10,
                                  "planar": 10}).set_index("track_id")
    assert df.loc["good", "status"] == "ok"
    assert "too short" in df.loc["short", "status"]
    assert "gaps" in df.loc["gap", "status"]
    assert "non-finite" in df.loc["nan", "status"] and "50-52" in df.loc["nan", "status"]
    assert "too few samples per beat" in df.loc["sparse", "status"]
    assert "fewer than one rotation" in df.loc["brief", "status"] and np.isnan(df.loc["brief", "psi1_deg"])
    assert df.loc["brief", "n_rotations"] == pytest.approx(20 * 10 / 360, rel=0.01)
    assert "no rotation" in df.loc["planar", "status"] and np.isinf(df.loc["planar", "dT_rot_beats"])
    assert np.isinf(df.loc["planar", "pitch"]) and df.loc["planar", "progressive_speed"] == pytest.approx(30.0)
    assert len(df) == 7


def test_dimensionless_units_and_estimate_track():
    sc = Screw(beat_hz=1.0)
    ex = sc.exact()
    df = sc.table(fps=40, beats=30)  # t in beats when beat_hz = 1
    s = estimate_track(df, units={"length": "L", "time": "beat"}, n_boot=20)
    assert s["status"] == "ok"
    assert np.isnan(s["dT_rot_s"]) and np.isnan(s["beat_frequency_hz"])
    assert s["dT_rot_beats"] == pytest.approx(ex["dT_rot_beats"], rel=1e-6)
    assert s["progressive_speed"] == pytest.approx(sc.v, rel=1e-6)  # L per beat
    assert s.attrs["units"]["progressive_speed"] == "L/beat"


def test_planar_circular_swimming_curvature():
    """No advance along the axis (circular ribbon): pitch 0 and kappa_swim = 1 / average-path radius."""
    sc = Screw(v=0.0, theta_deg=30.0)
    ex = sc.exact()
    r = estimate(tracks_of([sc.table(fps=200, beats=40)]), n_boot=20).iloc[0]
    assert r["status"] == "ok"
    assert r["kappa_swim"] == pytest.approx(1 / ex["average_path_radius"], rel=1e-6)
    assert abs(r["pitch"]) < 1e-9 and abs(r["progressive_speed"]) < 1e-9
    helical = estimate(tracks_of([Screw().table(fps=200, beats=30)]), n_boot=0).iloc[0]
    hx = helical  # helical path: the curvature of the average-path helix, R / (R^2 + (p / 2 pi)^2)
    assert hx["kappa_swim"] == pytest.approx(
        hx["average_path_radius"] / (hx["average_path_radius"] ** 2 + (hx["pitch"] / (2 * np.pi)) ** 2), rel=1e-9)


@pytest.mark.parametrize("orientation", ["e3", "none"])
def test_beat_frequency_from_invariants_without_full_orientation(orientation):
    """Without body axes the beat comes from screw-invariant signals (no f +- f_rev sideband bias)."""
    sc = Screw()
    df = sc.table(fps=100, beats=40, noise_pos=0.2, noise_orient_deg=3, rng=np.random.default_rng(4),
                  orientation=orientation)
    r = estimate(Tracks(df, {"units": {"length": "um", "time": "s"}}), n_boot=0).iloc[0]
    assert r["beat_frequency_source"] == "estimated"
    assert r["beat_frequency_hz"] == pytest.approx(sc.beat_hz, rel=3e-3)
    assert r["pitch"] == pytest.approx(sc.exact()["pitch"], rel=0.02)


def test_2d_track_is_flagged():
    df = Screw().table(fps=100, beats=30).drop(columns="z")
    r = estimate(tracks_of([df]), n_boot=0).iloc[0]
    assert "2D track" in r["status"]
