"""One-beat kinematics, screw decomposition and exact observables against analytic motions.

These use body-frame velocity functions with closed-form trajectories, so they test
sim.kinematics and sim.simulate without the hydrodynamic solver.
"""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.kinematics import PeriodicVelocities, Screw, continuous_roll, integrate_motion, lift
from sim.simulate import Simulation

TWO_PI = 2 * np.pi


def constant(U, Omega):
    """Constant body-frame velocities: an exact circular helix."""
    def vel(ph):
        n = len(np.atleast_1d(ph))
        return np.tile(U, (n, 1)), np.tile(Omega, (n, 1))
    return vel


def wobble(c=-0.95, beta=0.3):
    """R(t) = Rz(c t) Rx(beta sin t): body-frame Omega = c Rx(beta sin t)^T e3 + beta cos t e1.

    The roll about z per beat is exactly 2 pi c (here -342 deg, i.e. an apparent +18 deg in G).
    """
    def omega(t):
        t = np.atleast_1d(t)
        a = beta * np.sin(t)
        return np.column_stack([beta * np.cos(t), c * np.sin(a), c * np.cos(a)])

    def vel(ph):
        ph = np.atleast_1d(ph)
        U = np.column_stack([0.05 * np.cos(ph), 0.02 + 0 * ph, -0.03 + 0.01 * np.sin(2 * ph)])
        return U, omega(ph)

    def R_exact(t):
        t = np.atleast_1d(t)
        return Rotation.from_rotvec(np.outer(c * t, [0, 0, 1])) * Rotation.from_rotvec(
            np.outer(beta * np.sin(t), [1, 0, 0]))

    return vel, R_exact


def test_spectral_interpolation_exact_for_trigonometric_polynomials():
    def f(t):
        t = np.atleast_1d(t)
        return np.column_stack([1 + np.cos(t), np.sin(3 * t), 0.5 * np.cos(2 * t) - np.sin(t)])
    for M in (8, 9):
        ph = TWO_PI * np.arange(M) / M
        interp = PeriodicVelocities(f(ph), 2 * f(ph))
        tt = np.linspace(-3, 10, 57)
        U, Om = interp(tt)
        np.testing.assert_allclose(U, f(tt), atol=1e-13)
        np.testing.assert_allclose(Om, 2 * f(tt), atol=1e-13)
        np.testing.assert_allclose(interp.mean[0], [1, 0, 0], atol=1e-14)
        assert interp(0.3)[0].shape == (3,)


def test_spectral_interpolation_converges_geometrically():
    def f(t):
        t = np.atleast_1d(t)
        v = np.exp(0.8 * np.cos(t))[:, None] * np.ones(3)
        return v
    tt = np.linspace(0, TWO_PI, 101)
    errs = []
    for M in (8, 16, 32):
        ph = TWO_PI * np.arange(M) / M
        errs.append(np.abs(PeriodicVelocities(f(ph), f(ph))(tt)[0] - f(tt)).max())
    assert errs[1] < 1e-3 * errs[0] and errs[2] < 1e-13


def test_bad_velocity_samples_rejected():
    with pytest.raises(ValueError, match="shape"):
        PeriodicVelocities(np.zeros((2, 3)), np.zeros((2, 3)))


@pytest.mark.parametrize("omega", [0.3, -0.9, 0.6])
def test_constant_velocity_helix_exact(omega):
    v, u = 0.05, 0.02
    s = Simulation.from_velocities(constant([v, 0, -u], [0, 0, omega]), n_phases=8)
    ex = s.exact
    rho = v / abs(omega)
    wrapped = math.remainder(omega, 1.0)  # roll per beat in turns, wrapped to (-1/2, 1/2]
    assert ex["rotates"]
    assert ex["roll_per_beat_deg"] == pytest.approx(360 * omega, abs=1e-9)
    assert ex["dT_rot_beats"] == pytest.approx(1 / abs(omega), rel=1e-11)
    assert ex["dT_tra_beats"] == pytest.approx(1 / abs(wrapped), rel=1e-10)
    assert ex["helix_radius"] == pytest.approx(rho, rel=1e-10)
    if abs(omega) < 0.5:  # a uniform helix is its own average path: no wiggle
        assert ex["average_path_radius"] == pytest.approx(rho, rel=1e-10)
        assert ex["wiggle_amplitude"] == pytest.approx(0, abs=1e-12)
    else:  # the head circles faster than the slow revolution: a once-per-beat loop about the axis
        assert ex["average_path_radius"] == pytest.approx(0, abs=1e-12)
        assert ex["wiggle_amplitude"] == pytest.approx(rho, rel=1e-10)
    assert ex["progressive_speed"] == pytest.approx(TWO_PI * u, rel=1e-12)
    assert ex["pitch"] == pytest.approx(TWO_PI * u / abs(wrapped), rel=1e-10)
    assert ex["psi1_deg"] == pytest.approx(90, abs=1e-9)
    assert ex["psi2_deg"] == pytest.approx(90, abs=1e-9)
    assert ex["psi3_deg"] == pytest.approx(0, abs=1e-6)
    assert ex["gamma_deg"] == 0.0
    # kappa_swim: curvature of the average-path helix (it was NaN for helices before); torsion
    # right-handed positive: the cell turns by w about +xi3 per beat while advancing -v along it
    Ra, w, adv = ex["average_path_radius"], TWO_PI * wrapped, TWO_PI * u
    den = Ra * Ra * w * w + adv * adv
    assert ex["kappa_swim"] == pytest.approx(Ra * w * w / den, rel=1e-9, abs=1e-12)
    assert ex["path_torsion"] == pytest.approx(-w * adv / den, rel=1e-9)
    np.testing.assert_allclose(ex["precession_axis"], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(ex["axis_point"], [0, v / omega, 0], atol=1e-12)
    # the whole helix, 7 beats out, against the closed form
    t = np.linspace(0, 7 * TWO_PI, 301)
    x, R = s.trajectory(t)
    exact = np.column_stack([rho * np.sign(omega) * np.sin(omega * t),
                             v / omega * (1 - np.cos(omega * t)), -u * t])
    np.testing.assert_allclose(x, exact, atol=1e-11)
    assert np.allclose((R * Rotation.from_rotvec(np.outer(-omega * t, [0, 0, 1]))).magnitude(), 0, atol=1e-10)


def test_roll_past_180_followed_through_the_beat():
    vel, R_exact = wobble(c=-0.95)
    motion = integrate_motion(lambda t: tuple(a[0] for a in vel(t)))
    t = np.linspace(0, TWO_PI, 50)
    assert (motion(t)[1] * R_exact(t).inv()).magnitude().max() < 1e-10
    screw = Screw.from_motion(motion)
    # G alone shows a rotation of only 18 deg; the continuous roll is -342 deg
    assert np.degrees(screw.R.magnitude()) == pytest.approx(18, abs=1e-8)
    assert abs(np.degrees(screw.roll * np.sign(screw.axis[2]))) == pytest.approx(342, abs=1e-8)
    assert np.degrees(screw.roll * np.sign(screw.axis[2])) == pytest.approx(-342, abs=1e-8)
    s = Simulation.from_velocities(vel, n_phases=32)
    assert abs(s.exact["roll_per_beat_deg"]) == pytest.approx(342, abs=1e-7)
    assert s.exact["dT_rot_beats"] == pytest.approx(1 / 0.95, rel=1e-9)
    assert s.exact["dT_tra_beats"] == pytest.approx(1 / 0.05, rel=1e-7)
    # the roll about the axis is monotone through the beat: no jump from the 180 deg branch cut
    phi = continuous_roll(motion, screw.axis)
    assert np.abs(np.diff(phi)).max() < 0.01


def test_screw_decomposition_reproduces_G_and_its_powers():
    vel, _ = wobble(c=0.37)
    s = Simulation.from_velocities(vel, n_phases=32)
    sc = s.screw
    xg, Rg = s.motion(TWO_PI)
    # G maps the axis point to itself shifted along the axis
    np.testing.assert_allclose(xg[0] + Rg[0].apply(sc.point), sc.point + sc.advance * sc.axis, atol=1e-13)
    assert abs(sc.point @ sc.axis) < 1e-13
    # G^n from the screw equals n-fold composition
    x, R = np.zeros(3), Rotation.identity()
    for n in range(1, 6):
        x, R = xg[0] + Rg[0].apply(x), Rg[0] * R
        xn, Rn = sc.power([n])
        np.testing.assert_allclose(xn[0], x, atol=1e-12)
        assert (Rn[0] * R.inv()).magnitude() < 1e-12
    # and backwards in time
    x_back, _ = s.trajectory([-TWO_PI])
    np.testing.assert_allclose(xg[0] + Rg[0].apply(x_back[0]), 0, atol=1e-12)


def test_one_beat_matches_direct_integration_over_several_beats():
    vel, R_exact = wobble(c=-0.8, beta=0.4)
    one = Simulation.from_velocities(vel, n_phases=48)
    direct = Simulation.from_velocities(vel, method="direct", direct_beats=4)
    t = np.linspace(0, 4 * TWO_PI, 97)
    x1, R1 = one.trajectory(t)
    xd, Rd = direct.trajectory(t)
    assert np.abs(x1 - xd).max() < 1e-8
    assert (R1 * Rd.inv()).magnitude().max() < 1e-8
    assert (R1 * R_exact(t).inv()).magnitude().max() < 1e-8
    for k in ("psi1_deg", "psi2_deg", "psi3_deg", "dT_rot_beats", "helix_radius", "pitch"):
        assert one.exact[k] == pytest.approx(direct.exact[k], rel=1e-7), k


@pytest.mark.parametrize("c", [0.3, -0.7])
def test_psi_analytic_for_wobbling_spin(c):
    # R = Rz(c t) Rx(beta sin t): xi1 stays normal to z, xi2 tilts by -beta sin t, xi3 by
    # |beta sin t| -> psi = (90, 90, 2 beta / pi) exactly, n = +z (psi3 < 90)
    beta = 0.6
    vel, _ = wobble(c=c, beta=beta)
    ex = Simulation.from_velocities(vel).exact
    np.testing.assert_allclose(np.abs(ex["precession_axis"]), [0, 0, 1], atol=1e-12)
    assert ex["psi1_deg"] == pytest.approx(90, abs=1e-9)
    assert ex["psi2_deg"] == pytest.approx(90, abs=1e-9)
    assert ex["psi3_deg"] == pytest.approx(np.degrees(2 * beta / np.pi), abs=1e-7)
    assert ex["psi3_deg"] < 90
    # brute force over several whole beats agrees (rectangle rule; kinks at sin t = 0 limit it)
    s = Simulation.from_velocities(vel)
    t = np.linspace(0, 5 * TWO_PI, 5 * 2000, endpoint=False) + 1e-3
    _, R = s.trajectory(t)
    n = np.asarray(ex["precession_axis"])
    for i in range(3):
        ang = np.degrees(np.arccos(np.clip(R.as_matrix()[:, :, i] @ n, -1, 1))).mean()
        assert ang == pytest.approx(ex[f"psi{i + 1}_deg"], abs=1e-4)


def test_no_rotation_is_explicit():
    s = Simulation.from_velocities(constant([0.01, 0, -0.03], [0, 0, 0]), n_phases=8)
    ex = s.exact
    assert ex["rotates"] is False
    assert math.isinf(ex["dT_rot_beats"]) and math.isinf(ex["dT_tra_beats"]) and math.isinf(ex["pitch"])
    assert ex["kappa_swim"] == 0.0
    assert ex["progressive_speed"] == pytest.approx(TWO_PI * math.hypot(0.01, 0.03), rel=1e-12)
    assert ex["helix_radius"] == pytest.approx(0, abs=1e-12)
    x, _ = s.trajectory([10 * TWO_PI])
    np.testing.assert_allclose(x[0], 10 * TWO_PI * np.array([0.01, 0, -0.03]), atol=1e-11)


def test_planar_circle_gives_kappa_swim():
    v, u, w = 0.03, 0.04, 0.2  # in the xi1-xi3 plane, turning about xi2
    ex = Simulation.from_velocities(constant([v, 0, -u], [0, w, 0]), n_phases=8).exact
    rho = math.hypot(v, u) / w
    assert ex["rotates"] and ex["progressive_speed"] < 1e-12
    assert ex["pitch"] < 1e-10
    assert ex["average_path_radius"] == pytest.approx(rho, rel=1e-10)
    assert ex["kappa_swim"] == pytest.approx(1 / rho, rel=1e-10)
    assert ex["psi2_deg"] == pytest.approx(0, abs=1e-6)
    assert ex["psi1_deg"] == pytest.approx(90, abs=1e-9) and ex["psi3_deg"] == pytest.approx(90, abs=1e-9)


def test_lift_is_periodic_composition():
    vel, _ = wobble(c=0.2)
    s = Simulation.from_velocities(vel, n_phases=32)
    t = np.linspace(0, TWO_PI, 13)
    x0, R0 = lift(s.motion, s.screw, t)
    x3, R3 = lift(s.motion, s.screw, t + 3 * TWO_PI)
    G3x, G3R = s.screw.power([3])
    np.testing.assert_allclose(x3, G3x + G3R[0].apply(x0), atol=1e-12)
    assert (R3 * (G3R[0] * R0).inv()).magnitude().max() < 1e-12


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3))
def test_rigid_rotation_of_start_rotates_track_and_keeps_screw(rotvec, x0):
    """Any initial orientation R0 and position x0: the table is the rotated table, and the screw
    read off the rotated samples (one beat apart) has the same roll, advance and radius."""
    s = _WOBBLE_SIM
    R0 = Rotation.from_rotvec(rotvec)
    df, meta = s.track_table(beats=3, samples_per_beat=8)
    dfr, metar = s.track_table(beats=3, samples_per_beat=8, R0=R0, x0=x0)
    p = df[["x", "y", "z"]].to_numpy(copy=True)
    np.testing.assert_allclose(dfr[["x", "y", "z"]].to_numpy(), np.asarray(x0) + R0.apply(p), atol=1e-12)
    # one-beat map of the rotated track: G' = g'(2 pi) g'(0)^-1 must be a screw about R0 n
    q = dfr[["qx", "qy", "qz", "qw"]].to_numpy()
    Ra, Rb = Rotation.from_quat(q[0]), Rotation.from_quat(q[8])
    Gr = Rb * Ra.inv()
    n = np.asarray(metar["simulation"]["exact_track_units"]["precession_axis"])
    np.testing.assert_allclose(n, R0.apply(s.exact["precession_axis"]), atol=1e-12)
    assert abs(abs(Gr.as_rotvec() @ n) - Gr.magnitude()) < 1e-9  # rotation about n
    xa, xb = dfr[["x", "y", "z"]].to_numpy()[[0, 8]]
    assert abs((xb - xa) @ n) == pytest.approx(s.exact["progressive_speed"], rel=1e-10)
    for k, v in meta["simulation"]["exact_track_units"].items():
        if k not in ("precession_axis", "axis_point"):
            assert metar["simulation"]["exact_track_units"][k] == pytest.approx(v, nan_ok=True), k


_WOBBLE_SIM = Simulation.from_velocities(wobble(c=0.37)[0], n_phases=32)


def test_straight_swimming_axis_through_average_path():
    # no net rotation, but a beat-scale oscillation sideways: the central axis is the line of
    # travel through the average path, not through the start
    def vel(ph):
        ph = np.atleast_1d(ph)
        U = np.column_stack([0.05 * np.cos(ph), 0 * ph, -0.02 + 0 * ph])
        return U, np.zeros((len(ph), 3))
    ex = Simulation.from_velocities(vel, n_phases=8).exact
    assert ex["rotates"] is False
    # x1(t) = 0.05 sin t: average path at x1 = 0, the head swings 0.05 either side
    np.testing.assert_allclose(ex["axis_point"], [0, 0, 0], atol=1e-12)
    assert ex["helix_radius"] == pytest.approx(0.05, rel=1e-9)
    assert ex["wiggle_amplitude"] == pytest.approx(0.05, rel=1e-9)
    assert ex["average_path_radius"] == pytest.approx(0, abs=1e-12)

    def vel_shift(ph):  # cos -> sin: x1(t) = 0.05 (1 - cos t), average path at x1 = 0.05
        U, Om = vel(ph)
        U[:, 0] = 0.05 * np.sin(np.atleast_1d(ph))
        return U, Om
    ex = Simulation.from_velocities(vel_shift, n_phases=8).exact
    np.testing.assert_allclose(ex["axis_point"], [0.05, 0, 0], atol=1e-12)
    assert ex["helix_radius"] == pytest.approx(0.05, rel=1e-9)


def test_kappa_swim_and_torsion_of_a_helical_average_path():
    # constant body velocities: the head moves on an exact helix (no wiggle); its curvature and
    # torsion are those of the helix, R w^2 / (R^2 w^2 + v^2) and w v / (R^2 w^2 + v^2)
    for vz in (0.0, 1e-4, 0.01, 0.05):
        ex = Simulation.from_velocities(constant([0.03, 0, -0.04], [0, 0.2, vz]), n_phases=8).exact
        R, v = ex["average_path_radius"], ex["progressive_speed"]
        w = math.radians(ex["roll_per_beat_deg"])
        kappa = R * w * w / (R * R * w * w + v * v)
        assert ex["kappa_swim"] == pytest.approx(kappa, rel=1e-8)
        assert abs(ex["path_torsion"]) == pytest.approx(abs(w) * v / (R * R * w * w + v * v), rel=1e-8, abs=1e-12)
        # the average path's curvature and torsion equal the head path's (no wiggle here)
        assert ex["wiggle_amplitude"] < 1e-9 * max(R, 1e-3)
    straight = Simulation.from_velocities(constant([0, 0, -0.03], [0, 0, 0]), n_phases=8).exact
    assert straight["kappa_swim"] == 0.0 and straight["path_torsion"] == 0.0
