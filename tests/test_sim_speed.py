"""The fast LUT-point path gives the same numbers as the straightforward one (issue 12, item 5).

* all phases of a beat assembled from one vectorised geometry evaluation and solved with the
  owner-padded nearest-neighbour blocks == one ``solve`` per phase;
* the half-beat symmetry (xyz B = 0, kappa-model kappa0 = 0 with any torsion) == solving every
  phase, to 1e-9;
* the spectral (Chebyshev-Picard) one-beat integration == DOP853 at tight tolerance;
* a LUT point's observables and CASA columns == the values of the code before these changes
  (spermtrack 8ba8d59: per-phase assembly with reduceat, DOP853), to 1e-9 relative.
"""
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sim
from sim.kinematics import PeriodicVelocities, _rhs, integrate_motion

TWO_PI = 2 * np.pi
PHASES = TWO_PI * np.arange(16) / 16


def _rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max()


@pytest.mark.parametrize("layout", ["default", "legacy", "nearest"])
def test_all_phase_velocities_equal_one_solve_per_phase(layout):
    disc = {"default": None, "legacy": sim.Discretisation.legacy(),
            "nearest": sim.Discretisation.nearest()}[layout]
    solver = sim.MobilitySolver(sim.XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5), disc=disc)
    U, Om = solver.velocities(PHASES)
    one = [solver.solve(t) for t in PHASES]
    assert _rel(U, [b.U for b in one]) < 1e-12
    assert _rel(Om, [b.Omega for b in one]) < 1e-12
    # and the single-phase solve is the dense system's solution
    A, b = solver.system(PHASES[3])
    x = np.linalg.solve(A, b)
    assert _rel(x[-6:-3], one[3].U) < 1e-9 and _rel(x[-3:], one[3].Omega) < 1e-9


@pytest.mark.parametrize("wf", [sim.XYZWaveform(k=3 * np.pi, B=0.0, alpha=0.3),
                                sim.KappaWaveform(kappa0=0.0, tau=0.0),
                                sim.KappaWaveform(kappa0=0.0, tau=1.0),
                                sim.KappaWaveform(kappa0=0.0, tau=8.0, k=3 * np.pi)],
                         ids=["xyz-B0", "kappa-planar", "kappa-tau1", "kappa-tau8"])
def test_half_beat_symmetry_equals_the_full_solve(wf):
    # kappa(s, t + pi) = -kappa(s, t) for kappa0 = 0: the Frenet frame (T, -N, -B) of the curve
    # has curvature -kappa and the same torsion, and starts from R (e3, e1, e2) with R the
    # rotation by pi about xi3 -- so shape(t + pi) = R shape(t) for every torsion
    R = wf.half_beat_symmetry()
    np.testing.assert_array_equal(R, np.diag([-1.0, -1.0, 1.0]))
    s = np.linspace(0, 1, 41)
    for t in (0.3, 2.0):
        np.testing.assert_allclose(wf.centreline(s, t + np.pi), wf.centreline(s, t) @ R.T, atol=1e-11)
    solver = sim.MobilitySolver(wf)
    solved = []
    orig = solver._solve_phases
    solver._solve_phases = lambda t, *a, **k: solved.extend(t) or orig(t, *a, **k)
    U, Om = solver.velocities(PHASES)
    assert len(solved) == len(PHASES) // 2
    full = [solver.solve(t) for t in PHASES]
    assert _rel(U, [b.U for b in full]) < 1e-9
    assert _rel(Om, [b.Omega for b in full]) < 1e-9


def test_no_half_beat_symmetry_with_curvature_bias_or_shift():
    assert sim.KappaWaveform(kappa0=0.3, tau=0.5).half_beat_symmetry() is None
    assert sim.XYZWaveform(B=0.2, alpha=0.5).half_beat_symmetry() is None


@pytest.mark.parametrize("wf", [sim.XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5),
                                sim.XYZWaveform(k=np.pi, B=0.1, alpha=0.2, length_convention="zeta"),
                                sim.KappaWaveform(kappa0=0.3, tau=0.5)], ids=["xyz", "xyz-zeta", "kappa"])
def test_vectorised_sample_equals_pointwise_shape(wf):
    s = np.linspace(0, 1, 57)
    P, V = wf.sample(s, PHASES[:5])
    for i, t in enumerate(PHASES[:5]):
        np.testing.assert_allclose(P[i], wf.centreline(s, t), rtol=0, atol=1e-14)
        np.testing.assert_allclose(V[i], wf.velocity(s, t), rtol=0, atol=1e-13)


@pytest.mark.parametrize("wf", [sim.XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5),
                                sim.XYZWaveform(k=3 * np.pi, B=0.5, alpha=1.0),
                                sim.KappaWaveform(kappa0=0.3, tau=0.5)], ids=["xyz", "xyz-strong", "kappa"])
def test_spectral_one_beat_integration_equals_dop853(wf):
    U, Om = sim.MobilitySolver(wf).velocities(TWO_PI * np.arange(32) / 32)
    iv = PeriodicVelocities(U, Om)
    motion = integrate_motion(iv)
    y0 = np.concatenate([np.zeros(3), np.eye(3).ravel()])
    ref = solve_ivp(_rhs(iv), (0, TWO_PI), y0, method="DOP853", rtol=1e-13, atol=1e-15, dense_output=True)
    t = np.linspace(0, TWO_PI, 777)
    assert np.abs(motion.solution(t) - ref.sol(t)).max() < 1e-11


# Observables of two LUT points computed with spermtrack 8ba8d59 (before the fast path)
BEFORE = {
    "xyz": ({"model": "xyz", "k": TWO_PI, "asymmetry": 0.2, "out_of_plane": 0.5,
             "length_convention": "arclength"},
            {"psi1_deg": 87.84549492694664, "psi2_deg": 89.93931614433572, "psi3_deg": 6.703221049808325,
             "dT_rot_beats": 1.331209374283399, "dT_tra_beats": 4.019238214991919,
             "progressive_speed": 0.0246954060495901, "helix_radius": 0.04237028340627357,
             "average_path_radius": 0.03115402489489169, "wiggle_amplitude": 0.012016466147501221,
             "pitch": 0.09925671972925515, "kappa_swim": 25.53347573545497,
             "path_torsion": -12.947199036333837, "roll_per_beat_deg": -270.43078793956886,
             "casa_VCL_3d": 103.54988959712644, "casa_VSL_3d": 22.22657570924575,
             "casa_VAP_3d": 46.02182177746653, "casa_ALH_mean_3d": 1.0116478508646163,
             "casa_BCF_3d": 70.12658227848101, "casa_VCL_2d": 69.81799836817618,
             "casa_VAP_2d": 35.198456492717, "casa_ALH_max_2d": 1.3422389520779228,
             "casa_LIN_2d": 0.3183490848537268}),
    "kappa": ({"model": "kappa", "k": TWO_PI, "asymmetry": 0.3, "out_of_plane": 0.5},
              {"psi1_deg": 82.83953515055188, "psi2_deg": 88.70393752497041, "psi3_deg": 8.489681189525982,
               "dT_rot_beats": 12.251651050808551, "dT_tra_beats": 12.251651050808551,
               "progressive_speed": 0.005776539074992472, "helix_radius": 0.03318394859463544,
               "average_path_radius": 0.014278488315778593, "wiggle_amplitude": 0.019492932601898324,
               "pitch": 0.07077214102816817, "kappa_swim": 43.170427008309744,
               "path_torsion": 34.05544658754001, "roll_per_beat_deg": -29.383794764236427,
               "casa_VCL_3d": 69.51016737518935, "casa_VSL_3d": 5.198966479591802,
               "casa_VAP_3d": 9.49575637320868, "casa_ALH_mean_3d": 1.680372906078883,
               "casa_BCF_3d": 37.9746835443038, "casa_VCL_2d": 46.69634667734497,
               "casa_VAP_2d": 7.555964318770916, "casa_ALH_max_2d": 1.6970756688217763,
               "casa_LIN_2d": 0.11133399956939104}),
}


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_lut_point_unchanged_by_the_fast_path(name):
    from spermtrack.lut.build import DEFAULT_TRACK
    from spermtrack.lut.point import simulate_point

    task, before = BEFORE[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = simulate_point(task, {"casa": True, "track": dict(DEFAULT_TRACK), "n_phases": 32})
    for k, v in before.items():
        assert out[k] == pytest.approx(v, rel=1e-9), k


@pytest.mark.parametrize("layout", ["default", "nearest", "refined"])
def test_mixed_precision_refinement_reaches_the_double_precision_solve(layout, monkeypatch):
    # the single-precision Schur complement is only a preconditioner: iterative refinement
    # against the exact residual gives the double-precision answer, in two steps here
    import sim.mobility as mob

    disc = {"default": None, "nearest": sim.Discretisation.nearest(),
            "refined": sim.Discretisation().refined(1.5)}[layout]
    solver = sim.MobilitySolver(sim.KappaWaveform(kappa0=0.3, tau=0.5), disc=disc)
    steps = []
    residual = mob._schur_residual
    monkeypatch.setattr(mob, "_schur_residual", lambda *a: steps.append(1) or residual(*a))
    assert solver.mixed_precision
    U, Om = solver.velocities(PHASES)
    groups = len(PHASES) if solver._global else 1  # global owners: one phase at a time
    assert groups <= len(steps) <= 3 * groups
    solver.mixed_precision = False
    U64, Om64 = solver.velocities(PHASES)
    assert _rel(U, U64) < 1e-12 and _rel(Om, Om64) < 1e-12
    # and against the dense system of the full problem (heads forces included)
    solver.mixed_precision = True
    one = solver.solve(PHASES[5])
    A, b = solver.system(PHASES[5])
    x = np.linalg.solve(A, b)
    assert _rel(x[-6:-3], one.U) < 1e-12 and _rel(x[-3:], one.Omega) < 1e-12
    assert _rel(x[:-6], one.force_density.ravel()) < 1e-10
    # the single-precision complement alone is not that accurate: the refinement does the work
    _, head, B, _ = solver._blocks(PHASES[:1])
    S64, S32 = mob._schur(head, B, np.float64), mob._schur(head, B, np.float32)
    assert 1e-9 < _rel(S32, S64) < 1e-5


def test_refinement_that_does_not_contract_falls_back_to_double_precision(monkeypatch):
    import sim.mobility as mob

    solver = sim.MobilitySolver(sim.XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5))
    solver.mixed_precision = False
    U64, Om64 = solver.velocities(PHASES[:4])
    solver.mixed_precision = True
    # a poor approximate complement, 3 S: each step keeps 2/3 of the error, so the solver
    # gives up on the refinement and solves with the double-precision complement
    orig, kinds = mob._schur, []

    def poor(head, B, dtype=np.float64):
        kinds.append(np.dtype(dtype).name)
        return orig(head, B, np.float64) * (3.0 if dtype == np.float32 else 1.0)

    monkeypatch.setattr(mob, "_schur", poor)
    U, Om = solver.velocities(PHASES[:4])
    assert kinds == ["float32", "float64"]
    assert _rel(U, U64) < 1e-13 and _rel(Om, Om64) < 1e-13


def test_continuous_roll_from_matrices_equals_the_rotation_path():
    from scipy.spatial.transform import Rotation

    from sim.kinematics import continuous_roll

    # a motion turning by 3.4 turns about a tilted axis, passing through angle pi several times
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

    class Spin:
        t_end = TWO_PI

        def matrices(self, t):
            return Rotation.from_rotvec(np.outer(3.4 * np.asarray(t), axis)).as_matrix()

        def __call__(self, t):
            return None, Rotation.from_matrix(self.matrices(t))

    class RotationOnly(Spin):
        matrices = None  # type: ignore[assignment]

        def __call__(self, t):
            return None, Rotation.from_rotvec(np.outer(3.4 * np.asarray(t), axis))

    for n in (4096, 333):
        fast, slow = continuous_roll(Spin(), axis, n), continuous_roll(RotationOnly(), axis, n)
        assert abs(fast[-1] - slow[-1]) < 1e-12
        assert abs(fast[-1] - 3.4 * TWO_PI) < 1e-9
        assert np.abs(fast - slow).max() < 1e-9


def test_solvers_of_one_head_share_the_read_only_setup():
    a = sim.MobilitySolver(sim.XYZWaveform())
    b = sim.MobilitySolver(sim.KappaWaveform(kappa0=0.2, tau=0.1))
    assert a.head_quad is b.head_quad and a.quadrature == b.quadrature
    assert not a.head_points.flags.writeable
    c = sim.MobilitySolver(sim.XYZWaveform(), head=sim.Head(a1=0.03))
    assert c.head_quad is not a.head_quad and not np.allclose(c.head_quad, a.head_quad)


def test_track_positions_are_the_track_tables_positions():
    from scipy.spatial.transform import Rotation

    from sim.tracks import track_positions

    res = sim.simulate(sim.XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5))
    R0 = Rotation.from_rotvec([0.3, -1.1, 0.4])
    df, _ = res.track_table(fps=200.0, duration_s=4.0, length_um=45.0, beat_hz=20.0, R0=R0)
    t, pos = track_positions(res, fps=200.0, duration_s=4.0, beat_hz=20.0, length_um=45.0, R0=R0)
    np.testing.assert_array_equal(t, df["t"].to_numpy())
    np.testing.assert_array_equal(pos, df[["x", "y", "z"]].to_numpy())
    # and the positions-only trajectory is the trajectory's, over many beats and before t = 0
    phases = np.linspace(-7.0, 60.0, 401)
    np.testing.assert_array_equal(res.positions(phases), res.trajectory(phases)[0])


def test_keep_freed_memory_is_set_once_and_changes_no_result():
    import platform
    import sys

    from sim.allocator import keep_freed_memory

    wf = sim.XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5)
    before = sim.MobilitySolver(wf).velocities(PHASES[:3])
    first = keep_freed_memory()
    assert keep_freed_memory() is first  # idempotent
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        assert first  # both thresholds accepted (the mmap threshold within its 32 MiB limit)
    after = sim.MobilitySolver(wf).velocities(PHASES[:3])
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])


@pytest.mark.parametrize("kappa0, tau, k", [(0.0, 0.0, TWO_PI), (0.3, 0.5, TWO_PI), (0.6, 5.0, 3 * np.pi),
                                            (0.3, 20.0, TWO_PI), (0.6, 1e-3, np.pi)])
def test_spectral_frenet_serret_equals_tight_dop853(kappa0, tau, k):
    s = np.linspace(0.0, 1.0, 97)
    t = TWO_PI * np.arange(16) / 16
    wf = sim.KappaWaveform(kappa0=kappa0, tau=tau, k=k, rtol=1e-13, atol=1e-14)
    ref = wf.integrate(s, t, method="dop853")
    fast = wf.integrate(s, t)
    assert np.abs(fast - ref).max() < 1e-12
    # unit speed (arclength parametrisation) and the junction at the origin, to rounding
    assert np.abs(fast[:, 0]).max() == 0.0
    dense = wf.integrate(np.linspace(0.0, 1.0, 2001), t)
    length = np.linalg.norm(np.diff(dense, axis=1), axis=-1).sum(axis=1)
    assert np.abs(length - 1.0).max() < 1e-6  # chord sum of 2000 chords
    assert wf.integrate(s, 0.7).shape == (97, 3)
    with pytest.raises(ValueError, match="method"):
        wf.integrate(s, t, method="rk4")


def test_phases_solved_in_memory_bounded_groups_give_the_same_velocities(monkeypatch):
    import sim.mobility as mob

    solver = sim.MobilitySolver(sim.XYZWaveform(k=TWO_PI, B=0.2, alpha=0.5))
    U, Om = solver.velocities(PHASES)
    calls = []
    orig = solver._solve_phases
    monkeypatch.setattr(solver, "_solve_phases", lambda p, *a, **k: calls.append(len(p)) or orig(p, *a, **k))
    monkeypatch.setattr(mob, "SOLVE_BYTES", 3 * 1_336_320)  # three default phases' blocks
    U3, Om3 = solver.velocities(PHASES)
    assert calls == [3] * 5 + [1]
    assert _rel(U3, U) < 1e-13 and _rel(Om3, Om) < 1e-13


@pytest.mark.slow
def test_bench_reports_points_floor_and_the_default_table():
    from sim.bench import BEFORE, run

    res = run(repeats=1, direct_beats=1)
    for key in ("solve_cpu_ms", "beat_cpu_s", "point_cpu_s", "lut_point_cpu_s", "lut_point_cpu_s_best",
                "lut_point_kappa_cpu_s", "floor_point_cpu_s", "default_lut_2cores_mix_s"):
        assert np.isfinite(res[key]) and res[key] > 0, key
    assert res["floor_point_s"] == pytest.approx(res["n_phases"] * res["lu_ms"] / 1e3)
    assert res["default_lut_2cores_s"] == pytest.approx(1100 * res["lut_point_cpu_s"] / 2)
    mix = 1100 * (3 * res["lut_point_cpu_s"] + res["lut_point_kappa_cpu_s"]) / 8
    assert res["default_lut_2cores_mix_s"] == pytest.approx(mix)
    assert res["lut_point_cpu_s_best"] <= res["lut_point_cpu_s"]
    assert res["before"] == BEFORE and res["n_unknowns"] == 414
