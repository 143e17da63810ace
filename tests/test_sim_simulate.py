"""simulate() with the regularized-Stokeslet solver: symmetry, convergence, direct reference,
invariance, track tables and measurement noise (issue 3 acceptance, long-time kinematics part).

Fast tests use a coarse discretisation (the kinematics do not depend on the resolution); the
default-resolution versions are marked slow.
"""
import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import sim
from sim.simulate import DEFAULT_N_PHASES

TWO_PI = 2 * np.pi
COARSE = sim.Discretisation(head_force_n=2, head_quad_n=5, flag_force=15, flag_quad=40)
LENGTH_KEYS = ("helix_radius", "average_path_radius", "wiggle_amplitude")
KEYS = ("psi1_deg", "psi2_deg", "psi3_deg", "dT_rot_beats", "dT_tra_beats", "progressive_speed",
        "pitch") + LENGTH_KEYS


@pytest.fixture(scope="module")
def asym():
    """An asymmetric 3D beat on the coarse discretisation (shared by several tests)."""
    return sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.5), disc=COARSE, n_phases=16)


def relative_changes(a: dict, b: dict) -> dict:
    """|a - b| relative to |b|; lengths relative to the helix radius (some are ~0 by symmetry)."""
    out = {}
    for k in KEYS:
        scale = b["helix_radius"] if k in LENGTH_KEYS else abs(b[k])
        out[k] = abs(a[k] - b[k]) / scale
    return out


@pytest.mark.parametrize("alpha", [0.2, 1.0])
def test_symmetric_beat_gives_psi12_90(alpha):
    # default discretisation: it keeps the beat's symmetry (the coarse one does not, ~4e-3 deg)
    s = sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.0, alpha=alpha), n_phases=12)
    ex = s.exact
    assert ex["rotates"]
    assert ex["psi1_deg"] == pytest.approx(90.0, abs=1e-6)
    assert ex["psi2_deg"] == pytest.approx(90.0, abs=1e-6)
    assert 0 < ex["psi3_deg"] < 90
    if alpha < 1:
        # at B = 0 the average path runs along the central axis (the half-beat symmetry
        # puts the head on opposite sides of it). At alpha = 1 the cell spins about its long axis
        # and the head centre revolves slowly off the axis instead (see README).
        assert ex["average_path_radius"] < 1e-6 * ex["helix_radius"]


def test_asymmetry_moves_psi1_off_90(asym):
    assert abs(asym.exact["psi1_deg"] - 90) > 0.5


def test_phase_sample_convergence():
    """Observables change < 1e-3 (relative) when M doubles from the default."""
    wf = sim.XYZWaveform(k=np.pi, B=0.2, alpha=0.5)
    solver = sim.MobilitySolver(wf, disc=COARSE)
    a = sim.simulate(wf, solver=solver).exact
    b = sim.simulate(wf, solver=solver, n_phases=2 * DEFAULT_N_PHASES).exact
    changes = relative_changes(a, b)
    assert max(changes.values()) < 1e-3, changes


def test_one_beat_agrees_with_direct_over_two_beats():
    wf = sim.XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.5)
    # very coarse: ~1400 solves in the direct integration; the kinematics do not care
    solver = sim.MobilitySolver(wf, disc=sim.Discretisation(head_force_n=2, head_quad_n=4,
                                                            flag_force=10, flag_quad=25))
    direct = sim.simulate(wf, solver=solver, method="direct", direct_beats=2)
    one = sim.simulate(wf, solver=solver)  # default M
    t = np.linspace(0, 2 * TWO_PI, 41)
    xd, Rd = direct.trajectory(t)
    x1, R1 = one.trajectory(t)
    assert np.abs(x1 - xd).max() <= 1e-6
    assert (R1 * Rd.inv()).magnitude().max() <= 1e-6
    for k in KEYS:
        assert one.exact[k] == pytest.approx(direct.exact[k], rel=1e-5, abs=1e-9), k


def test_roll_past_180_near_circular_beat():
    s = sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.3, alpha=0.99), disc=COARSE, n_phases=12)
    ex = s.exact
    roll = ex["roll_per_beat_deg"]
    assert abs(roll) > 270  # G alone would report 360 - |roll| < 90
    assert ex["dT_rot_beats"] == pytest.approx(360 / abs(roll), rel=1e-12)
    assert ex["dT_tra_beats"] == pytest.approx(360 / (360 - abs(roll)), rel=1e-9)
    # independent check: the azimuth of xi1 about n, followed densely over 20 beats
    n = np.asarray(ex["precession_axis"])
    t = np.linspace(0, 20 * TWO_PI, 20 * 400)
    _, R = s.trajectory(t)
    xi1 = R.as_matrix()[:, :, 0]
    e_a = np.cross(n, [1.0, 0, 0])
    e_a /= np.linalg.norm(e_a)
    e_b = np.cross(n, e_a)
    az = np.unwrap(np.arctan2(xi1 @ e_b, xi1 @ e_a))
    assert np.degrees(az[-1] - az[0]) / 20 == pytest.approx(roll, abs=18)


def test_rigid_rotation_of_initial_orientation(asym):
    R0 = Rotation.from_rotvec([0.4, -1.1, 2.0])
    x0 = [3.0, -2.0, 1.0]
    df, meta = asym.track_table(beats=6, samples_per_beat=40)
    dfr, metar = asym.track_table(beats=6, samples_per_beat=40, R0=R0, x0=x0)
    p, pr = df[["x", "y", "z"]].to_numpy(copy=True), dfr[["x", "y", "z"]].to_numpy(copy=True)
    np.testing.assert_allclose(pr, x0 + R0.apply(p), atol=1e-13)
    Q = Rotation.from_quat(df[["qx", "qy", "qz", "qw"]].to_numpy())
    Qr = Rotation.from_quat(dfr[["qx", "qy", "qz", "qw"]].to_numpy())
    assert ((R0 * Q) * Qr.inv()).magnitude().max() < 1e-12
    ex, exr = meta["simulation"]["exact_track_units"], metar["simulation"]["exact_track_units"]
    for k in KEYS + ("roll_per_beat_deg", "gamma_deg"):
        assert exr[k] == pytest.approx(ex[k], rel=1e-12), k
    np.testing.assert_allclose(exr["precession_axis"], R0.apply(ex["precession_axis"]), atol=1e-13)
    # the observables recomputed from the rotated table: psi about the rotated axis,
    # helix radius about the rotated axis (the table covers whole beats, psi is beat-periodic)
    n = np.asarray(exr["precession_axis"])
    dfr = dfr.iloc[:-1]
    Qr = Rotation.from_quat(dfr[["qx", "qy", "qz", "qw"]].to_numpy())
    for i in range(3):
        ang = np.degrees(np.arccos(np.clip(Qr.as_matrix()[:, :, i] @ n, -1, 1))).mean()
        assert ang == pytest.approx(asym.exact[f"psi{i + 1}_deg"], abs=0.01)
    d = dfr[["x", "y", "z"]].to_numpy(copy=True) - np.asarray(exr["axis_point"])
    radial = np.linalg.norm(d - np.outer(d @ n, n), axis=1)
    assert radial.max() == pytest.approx(asym.exact["helix_radius"], rel=2e-3)


def test_track_table_dimensionless(asym):
    df, meta = asym.track_table(beats=3, samples_per_beat=20, track_id="cell7")
    assert list(df.columns) == ["track_id", "t", "x", "y", "z", "qw", "qx", "qy", "qz"]
    assert len(df) == 61 and (df["track_id"] == "cell7").all()
    np.testing.assert_allclose(df["t"].to_numpy(), np.arange(61) / 20)
    assert meta["units"] == {"length": "L", "time": "beat"} and meta["fps"] == 20
    assert meta["source_format"] == "simulation"
    q = df[["qw", "qx", "qy", "qz"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-12)
    assert (np.einsum("ij,ij->i", q[1:], q[:-1]) > 0).all()  # sign-continuous
    simmeta = meta["simulation"]
    assert simmeta["model"] == "xyz" or "xyz" in str(simmeta["model"]).lower()
    assert simmeta["params"]["B"] == 0.2 and simmeta["n_phases"] == 16
    assert simmeta["exact"] == asym.exact
    json.dumps(meta)  # JSON-able


def test_track_table_dimensional_units(asym):
    L, f = 45.0, 20.0
    df, meta = asym.track_table(fps=100.0, duration_s=0.5, length_um=L, beat_hz=f)
    assert len(df) == 51 and meta["fps"] == 100.0
    assert meta["units"] == {"length": "um", "time": "s"}
    assert meta["beat_frequency_hz"] == f and meta["flagellum_length_um"] == L
    x, _ = asym.trajectory(TWO_PI * f * df["t"].to_numpy())
    np.testing.assert_allclose(df[["x", "y", "z"]].to_numpy(), L * x, atol=1e-12)
    ex, exd = asym.exact, meta["simulation"]["exact_track_units"]
    assert exd["helix_radius"] == pytest.approx(L * ex["helix_radius"])
    assert exd["progressive_speed"] == pytest.approx(L * f * ex["progressive_speed"])  # um/s
    assert exd["dT_rot_s"] == pytest.approx(ex["dT_rot_beats"] / f)
    # beats/samples_per_beat with beat_hz: time in seconds
    df2, meta2 = asym.track_table(beats=2, samples_per_beat=10, beat_hz=f)
    assert df2["t"].iloc[-1] == pytest.approx(2 / f) and meta2["fps"] == pytest.approx(200)


def test_track_table_bad_arguments(asym):
    with pytest.raises(ValueError, match="beat_hz"):
        asym.track_table(fps=50.0, duration_s=1.0)
    with pytest.raises(ValueError, match="not both"):
        asym.track_table(beats=2, fps=50.0, duration_s=1.0, beat_hz=10.0)
    with pytest.raises(ValueError, match="noise"):
        asym.track_table(noise_pos=-1.0)


def test_measurement_noise_statistics(asym):
    clean, _ = asym.track_table(beats=100, samples_per_beat=50, length_um=45.0)
    noisy, meta = asym.track_table(beats=100, samples_per_beat=50, length_um=45.0, noise_pos=0.2,
                                   noise_orient_deg=3.0, seed=7)
    again, _ = asym.track_table(beats=100, samples_per_beat=50, length_um=45.0, noise_pos=0.2,
                                noise_orient_deg=3.0, seed=7)
    assert noisy.equals(again)  # reproducible from the seed
    n = len(noisy)
    dp = (noisy[["x", "y", "z"]] - clean[["x", "y", "z"]]).to_numpy()
    # sample std of a Gaussian: relative standard error 1/sqrt(2n) ~ 0.4 %
    np.testing.assert_allclose(dp.std(axis=0), 0.2, rtol=5 * (2 * n) ** -0.5)
    assert abs(dp.mean()) < 5 * 0.2 / math.sqrt(3 * n)
    Qc = Rotation.from_quat(clean[["qx", "qy", "qz", "qw"]].to_numpy())
    Qn = Rotation.from_quat(noisy[["qx", "qy", "qz", "qw"]].to_numpy())
    e = np.degrees((Qn * Qc.inv()).as_rotvec())
    np.testing.assert_allclose(e.std(axis=0), 3.0, rtol=5 * (2 * n) ** -0.5)
    rms = math.sqrt((e ** 2).sum(axis=1).mean())
    assert rms == pytest.approx(meta["simulation"]["noise"]["orientation_rms_angle_deg"], rel=0.02)
    assert rms == pytest.approx(math.sqrt(3) * 3.0, rel=0.02)
    assert meta["simulation"]["exact"] == asym.exact  # ground truth kept


def test_centreline_attached_to_head(asym):
    t = np.array([0.0, 1.0, 7.5])
    c = asym.centreline(t, n_points=200)
    assert c.shape == (3, 200, 3)
    x, R = asym.trajectory(t)
    np.testing.assert_allclose(c[:, 0], x + R.apply(sim.Head().junction), atol=1e-12)
    lengths = np.linalg.norm(np.diff(c, axis=1), axis=2).sum(axis=1)
    np.testing.assert_allclose(lengths, 1.0, rtol=1e-3)  # unit arclength convention


def test_no_rotation_for_planar_symmetric_beat():
    s = sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.0, alpha=0.0), n_phases=12)
    ex = s.exact
    assert ex["rotates"] is False
    assert math.isinf(ex["dT_rot_beats"]) and math.isinf(ex["pitch"])
    assert ex["kappa_swim"] == 0.0 and ex["progressive_speed"] > 0
    assert ex["average_path_radius"] == pytest.approx(0, abs=1e-12)


@pytest.mark.slow
def test_default_resolution_convergence_and_direct():
    """Default discretisation: M-doubling < 1e-3 over models; direct over 3 beats <= 1e-6."""
    cases = [sim.XYZWaveform(k=k, B=B, alpha=a) for k, B, a in
             [(np.pi, 0.2, 0.5), (2 * np.pi, 0.5, 0.01), (3 * np.pi, 0.2, 0.5), (2 * np.pi, 0.0, 0.1)]]
    cases += [sim.KappaWaveform(kappa0=0.3, tau=2.0)]
    for wf in cases:
        solver = sim.MobilitySolver(wf)
        a = sim.simulate(wf, solver=solver).exact
        b = sim.simulate(wf, solver=solver, n_phases=2 * DEFAULT_N_PHASES).exact
        assert max(relative_changes(a, b).values()) < 1e-3, wf
    wf = cases[0]
    solver = sim.MobilitySolver(wf)
    direct = sim.simulate(wf, solver=solver, method="direct", direct_beats=3)
    one = sim.simulate(wf, solver=solver)  # default M
    t = np.linspace(0, 3 * TWO_PI, 61)
    (xd, Rd), (x1, R1) = direct.trajectory(t), one.trajectory(t)
    assert np.abs(x1 - xd).max() <= 1e-6
    assert (R1 * Rd.inv()).magnitude().max() <= 1e-6


def test_kappa_model_kappa_swim_continuous_at_the_planar_limit():
    # tau = 0: planar circling, kappa_swim = 1 / R; a little torsion makes the average path a
    # helix of small pitch whose curvature tends to the planar value (it was NaN for tau > 0).
    # By tau = 0.01 the path itself has changed (its axis tilts towards the head axis and its
    # radius drops from 2.7 L to 0.13 L) and the curvature has moved by 11 %.
    taus = (0.0, 1e-4, 1e-3, 3e-3, 0.01)
    res = {tau: sim.simulate(sim.KappaWaveform(kappa0=0.3, tau=tau)).exact for tau in taus}
    k0 = res[0.0]["kappa_swim"]
    assert np.isfinite(k0) and k0 == pytest.approx(1 / res[0.0]["average_path_radius"], rel=1e-6)
    for tau in (1e-4, 1e-3, 3e-3):
        assert res[tau]["kappa_swim"] == pytest.approx(k0, rel=0.02), tau
    k = np.array([res[t]["kappa_swim"] for t in taus])
    assert np.all(np.diff(k) > 0) and k[-1] / k0 - 1 < 0.15  # smooth, no jump
    assert res[1e-4]["kappa_swim"] == pytest.approx(k0, rel=1e-4)
    tors = np.array([res[t]["path_torsion"] for t in taus])
    assert abs(tors[0]) < 1e-6 * k0 and np.all(np.isfinite(tors)) and np.all(np.diff(np.abs(tors)) > 0)
