"""Regularized Stokeslets, nearest-neighbour discretisation and the mobility problem."""
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

import sim
from sim.exact import ellipsoid_integrals, ellipsoid_resistance
from sim.geometry import Discretisation, Head, check_ownership, nearest_neighbour_matrix
from sim.stokeslet import nn_block, stokeslet, stokeslet_matrix

# --------------------------------------------------------------------------- exact results


def test_exact_sphere_and_quadrature():
    a = 0.7
    drag, rot = ellipsoid_resistance(a, a, a)
    assert np.allclose(drag, 6 * np.pi * a, rtol=1e-14)
    assert np.allclose(rot, 8 * np.pi * a**3, rtol=1e-14)
    a1, a2, a3 = 1.6, 1.0, 2.0
    D = lambda lam: np.sqrt((a1**2 + lam) * (a2**2 + lam) * (a3**2 + lam))  # noqa: E731
    chi, alpha = ellipsoid_integrals(a1, a2, a3)
    assert chi == pytest.approx(quad(lambda lam: 1 / D(lam), 0, np.inf)[0], rel=1e-10)
    for i, ai in enumerate((a1, a2, a3)):
        ref = quad(lambda lam: 1 / ((ai**2 + lam) * D(lam)), 0, np.inf)[0]
        assert alpha[i] == pytest.approx(ref, rel=1e-10)


def test_exact_prolate_spheroid_closed_forms():
    # Chwang & Wu (1975) closed forms for a prolate spheroid, semi-axes a (along ξ3) > b
    a, b = 2.0, 1.0
    e = np.sqrt(1 - b * b / (a * a))
    L = np.log((1 + e) / (1 - e))
    drag, rot = ellipsoid_resistance(b, b, a)
    assert drag[2] == pytest.approx(16 * np.pi * a * e**3 / ((1 + e * e) * L - 2 * e), rel=1e-12)
    assert drag[0] == pytest.approx(32 * np.pi * a * e**3 / (2 * e + (3 * e * e - 1) * L), rel=1e-12)
    assert rot[2] == pytest.approx(32 / 3 * np.pi * a * b * b * e**3 / (2 * e - (1 - e * e) * L),
                                   rel=1e-12)
    assert rot[0] == pytest.approx(32 / 3 * np.pi * a * b * b * e**3 * (2 - e * e)
                                   / ((1 - e * e) * ((1 + e * e) * L - 2 * e)), rel=1e-12)


# --------------------------------------------------------------------------- kernel


def test_stokeslet_far_field_symmetry_and_divergence_free():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5, 3))
    x = X + 50 * rng.normal(size=(5, 3))
    eps = 1e-2
    G = stokeslet(x, X, eps)[np.arange(5), np.arange(5)]
    r = x - X
    rn = np.linalg.norm(r, axis=1)
    singular = (np.eye(3) + r[:, :, None] * r[:, None, :] / rn[:, None, None] ** 2) \
        / (8 * np.pi * rn[:, None, None])
    assert np.allclose(G, singular, rtol=1e-6)
    assert np.allclose(G, np.swapaxes(G, 1, 2))
    # ∇·G = 0 exactly for the Cortez–Fauci–Medovikov blob (central differences, near the blob)
    x0 = X[:1] + np.array([[0.7, -0.4, 0.2]]) * eps
    h = 1e-6
    div = np.zeros(3)
    for a in range(3):
        dx = np.zeros(3)
        dx[a] = h
        div += (stokeslet(x0 + dx, X[:1], eps)[0, 0, a] - stokeslet(x0 - dx, X[:1], eps)[0, 0, a]) / (2 * h)
    assert np.max(np.abs(div)) < 1e-6 * np.max(np.abs(stokeslet(x0, X[:1], eps))) / eps
    # at r = 0 the kernel is finite: (2ε² I)/(8π ε³) = I/(4π ε)
    assert np.allclose(stokeslet(X[:1], X[:1], eps)[0, 0], np.eye(3) / (4 * np.pi * eps))


def test_nn_block_equals_dense_product():
    rng = np.random.default_rng(2)
    force = rng.normal(size=(7, 3))
    quad_pts = rng.normal(size=(40, 3))
    nu = nearest_neighbour_matrix(force, quad_pts)
    check_ownership(nu, "test")
    w = rng.random(40)
    owner = nu.indices
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(7))
    dense = stokeslet_matrix(force, quad_pts, 0.1) @ sp.kron(sp.diags(w) @ nu, np.eye(3)).toarray()
    fast = nn_block(force, quad_pts[order], w[order], starts, 0.1)
    assert np.allclose(fast, dense, rtol=1e-13, atol=1e-15)


def test_ownership_check_names_the_problem():
    force = np.array([[0, 0, 0], [1, 0, 0], [50, 0, 0.0]])
    quad_pts = np.random.default_rng(3).random((20, 3))
    with pytest.raises(ValueError, match=r"head: force point\(s\) \[2\] own no quadrature point"):
        check_ownership(nearest_neighbour_matrix(force, quad_pts), "head")
    with pytest.raises(ValueError, match="at least as fine"):
        Discretisation(head_force_n=6, head_quad_n=4)


def test_default_discretisation_sizes_and_weights():
    solver = sim.MobilitySolver(sim.XYZWaveform())
    assert solver.n_force == 136 and solver.nu.shape == (700, 136)
    assert solver.n_unknowns == 414
    assert np.all(np.asarray(solver.nu.sum(axis=0)).ravel() >= 1)
    h = Head()
    X, w = h.surface(10)
    assert np.allclose(np.sum((X / h.semi_axes) ** 2, axis=1), 1.0)
    assert w.sum() == pytest.approx(h.area(), rel=2e-3)       # midpoint rule, O(n⁻²)
    assert h.surface(40)[1].sum() == pytest.approx(h.area(), rel=2e-4)
    # area weights (the legacy layout): the flagellum quadrature weights are chord lengths
    fl = sim.MobilitySolver(sim.XYZWaveform(), disc=Discretisation.legacy()).flagellum(0.7)
    assert fl["quad_weights"].sum() == pytest.approx(1.0, abs=1e-4)  # unit arclength
    # the default layout carries no weights (every quadrature point counts once)
    assert np.all(solver.flagellum(0.7)["quad_weights"] == 1.0) and np.all(solver.head_weights == 1.0)
    assert np.allclose(h.junction, [0, 0, h.a3])
    fine = Discretisation().refined(2)
    assert (fine.head_force_n, fine.head_quad_n, fine.flag_force, fine.flag_quad) == (8, 20, 80, 200)


# --------------------------------------------------------------------------- rigid head


def _sphere_errors(eps, nf, nq, a=1.0):
    R = sim.resistance_matrix(Head(a, a, a), Discretisation(eps=eps * a, head_force_n=nf,
                                                            head_quad_n=nq, flag_force=1, flag_quad=1))
    return (np.diag(R)[:3] / (6 * np.pi * a) - 1, np.diag(R)[3:] / (8 * np.pi * a**3) - 1, R)


def test_sphere_drag_and_torque_within_one_percent():
    drag_err, rot_err, R = _sphere_errors(0.02, 6, 30, a=0.5)
    assert np.all(np.abs(drag_err) < 0.01) and np.all(np.abs(rot_err) < 0.01)
    # no translation–rotation coupling for a sphere, resistance symmetric
    assert np.max(np.abs(R[:3, 3:])) < 1e-10 * R[0, 0] * 0.5
    assert np.allclose(R, R.T, atol=1e-10 * np.abs(R).max())


def test_sphere_converges_as_eps_and_spacing_shrink():
    errors = [np.abs(_sphere_errors(eps, nf, nq)[1]).max()
              for eps, nf, nq in [(0.2, 4, 8), (0.1, 4, 12), (0.05, 6, 20), (0.02, 6, 30)]]
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 0.01 < errors[0]


@pytest.mark.parametrize("axes", [(1.0 / 45, 1.0 / 45, 2.5 / 45), (1.6 / 45, 1.0 / 45, 2.0 / 45)],
                         ids=["prolate", "scalene_head"])
def test_ellipsoid_against_oberbeck_jeffery(axes):
    head = Head(*axes)
    drag, rot = ellipsoid_resistance(*axes)
    R0 = sim.resistance_matrix(head)  # defaults: ε = 0.25/45
    e_tr0, e_rot0 = np.diag(R0)[:3] / drag - 1, np.diag(R0)[3:] / rot - 1
    # at the defaults the error is set by ε (about 5 % in drag, 15-19 % in torque)
    assert np.all((0 < e_tr0) & (e_tr0 < 0.07)) and np.all((0 < e_rot0) & (e_rot0 < 0.2))
    # five times smaller ε (quadrature fine enough to resolve it): five times smaller error
    R1 = sim.resistance_matrix(head, Discretisation(eps=0.05 / 45, head_force_n=6, head_quad_n=30))
    e_tr1, e_rot1 = np.diag(R1)[:3] / drag - 1, np.diag(R1)[3:] / rot - 1
    assert np.all(np.abs(e_tr1) < 0.011) and np.all(np.abs(e_rot1) < 0.03)
    assert np.all(np.abs(e_tr1) < e_tr0 / 4) and np.all(np.abs(e_rot1) < e_rot0 / 4)
    # principal axes: no off-diagonal resistance (up to nearest-neighbour ties between
    # equidistant points, broken arbitrarily)
    assert np.max(np.abs(R1 - np.diag(np.diag(R1)))) < 1e-5 * np.abs(R1).max()


def test_rigid_resistance_rotates_with_the_head():
    rot = Rotation.from_rotvec([0.3, -0.5, 0.8])
    head = Head(orientation=rot)
    R = sim.resistance_matrix(head)
    R_ref = sim.resistance_matrix(Head())
    Q = rot.as_matrix()
    for blk in [(slice(0, 3), slice(0, 3)), (slice(3, 6), slice(3, 6))]:
        assert np.allclose(R[blk], Q @ R_ref[blk] @ Q.T, rtol=1e-3, atol=1e-3 * np.abs(R[blk]).max())
    F, T = sim.rigid_resistance([0, 0, 1.0], [0, 0, 0], head=Head())
    assert F == pytest.approx(R_ref[:3, 2]) and T == pytest.approx(R_ref[3:, 2])


# --------------------------------------------------------------------------- mobility


PH = np.linspace(0, 2 * np.pi, 8, endpoint=False)


def test_solution_satisfies_system_and_is_force_free():
    solver = sim.MobilitySolver(sim.XYZWaveform(B=0.2, alpha=0.5))
    A, b = solver.system(0.9)
    bv = solver.solve(0.9)
    x = np.concatenate([bv.force_density.ravel(), bv.U, bv.Omega])
    assert np.allclose(A @ x, b, atol=1e-12 * np.abs(b).max())
    assert np.max(np.abs(bv.forces.sum(axis=0))) < 1e-12 * np.abs(bv.forces).max()
    assert bv.points.shape == (136, 3) and bv.forces.shape == (136, 3)
    U, Om = solver.velocities(PH[:2])
    assert np.allclose(U[1], solver.solve(PH[1]).U) and np.allclose(Om[1], solver.solve(PH[1]).Omega)


@pytest.mark.parametrize("wf", [sim.XYZWaveform(B=0, alpha=0),
                                sim.XYZWaveform(B=0, alpha=0, k=np.pi, length_convention="zeta"),
                                sim.KappaWaveform(kappa0=0, tau=0)], ids=["xyz", "xyz-zeta", "kappa"])
def test_planar_symmetric_beat(wf):
    # beat in the ξ1–ξ3 plane, head symmetric about it: the mirror ξ2 → −ξ2 leaves the swimmer
    # invariant, so U2 = Ω1 = Ω3 = 0.  Half a beat later the shape is mirrored ξ1 → −ξ1, so
    # U1 and Ω2 change sign and U3 repeats.
    solver = sim.MobilitySolver(wf)
    ph = np.concatenate([PH[:4], PH[:4] + np.pi])
    U, Om = solver.velocities(ph)
    scale = np.abs(U).max()
    assert np.max(np.abs(U[:, 1])) < 1e-12 * scale
    assert np.max(np.abs(Om[:, [0, 2]])) < 1e-10 * np.abs(Om).max()
    assert np.allclose(U[4:, 0], -U[:4, 0], atol=1e-12 * scale)
    assert np.allclose(Om[4:, 1], -Om[:4, 1], atol=1e-10 * np.abs(Om).max())
    assert np.allclose(U[4:, 2], U[:4, 2], atol=1e-12 * scale)
    assert np.abs(U[:, 0]).max() > 1e-4 and np.abs(Om[:, 1]).max() > 1e-3  # not trivially zero
    assert U[:, 2].mean() < 0  # head first, towards −ξ3


def test_three_dimensional_symmetric_beat_half_beat_rotation():
    # B = 0, α ≠ 0: the shape half a beat later is the rotation by π about ξ3, and so are U, Ω
    solver = sim.MobilitySolver(sim.XYZWaveform(B=0, alpha=0.6))
    U, Om = solver.velocities([0.4, 0.4 + np.pi])
    flip = np.array([-1, -1, 1])
    assert np.allclose(U[1], flip * U[0], atol=1e-12 * np.abs(U).max())
    assert np.allclose(Om[1], flip * Om[0], atol=1e-12 * np.abs(Om).max())


class RotatedWaveform:
    """A user waveform: another waveform rotated rigidly about ξ3 (protocol test)."""

    name = "rotated"

    def __init__(self, base, angle):
        self.base, self.R = base, Rotation.from_rotvec([0, 0, angle])

    def centreline(self, s, t):
        return self.R.apply(self.base.centreline(s, t))

    def velocity(self, s, t):
        return self.R.apply(self.base.velocity(s, t))

    def params(self):
        return {"model": self.name}


def test_rotating_the_waveform_rotates_the_velocities():
    # axisymmetric head: rotating the beat about ξ3 must rotate U and Ω (equivariance)
    head = Head(1.2 / 45, 1.2 / 45, 2.0 / 45)
    base = sim.XYZWaveform(B=0.3, alpha=0.4)
    rot = RotatedWaveform(base, 0.9)
    assert isinstance(rot, sim.Waveform)
    U0, Om0 = sim.MobilitySolver(base, head).velocities([0.3, 2.0])
    U1, Om1 = sim.MobilitySolver(rot, head).velocities([0.3, 2.0])
    # the cube-sphere head points are not rotation invariant: agreement to discretisation level
    assert np.allclose(U1, rot.R.apply(U0), atol=2e-3 * np.abs(U0).max())
    assert np.allclose(Om1, rot.R.apply(Om0), atol=2e-3 * np.abs(Om0).max())


def test_small_amplitude_speed_scales_quadratically():
    # Taylor's swimming sheet / slender-body limit: mean swimming speed ∝ amplitude²
    ph = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    speeds = {}
    for amp in (0.004, 0.008, 0.016):
        U, _ = sim.MobilitySolver(sim.XYZWaveform(amplitude=amp)).velocities(ph)
        speeds[amp] = U[:, 2].mean()
    dev_small = speeds[0.008] / speeds[0.004] / 4 - 1
    dev_large = speeds[0.016] / speeds[0.008] / 4 - 1
    assert abs(dev_small) < 2e-3
    # the correction is O(amplitude²): doubling the amplitudes quadruples it
    assert dev_large / dev_small == pytest.approx(4.0, rel=0.05)
    U, Om = sim.MobilitySolver(sim.XYZWaveform(amplitude=0.0)).velocities(ph[:2])
    assert np.max(np.abs(U)) < 1e-15 and np.max(np.abs(Om)) < 1e-15


def test_kappa_model_swims_much_slower_than_xyz():
    ph = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    u_xyz = sim.MobilitySolver(sim.XYZWaveform()).velocities(ph)[0][:, 2].mean()
    u_kappa = sim.MobilitySolver(sim.KappaWaveform()).velocities(ph)[0][:, 2].mean()
    assert u_xyz < 0 and u_kappa < 0
    assert u_xyz / u_kappa > 3


def test_bad_waveform_is_rejected():
    with pytest.raises(TypeError, match="centreline"):
        sim.MobilitySolver(object())


def test_converges_under_refinement():
    # refining every point set 1.5× at fixed ε changes the phase velocities by ~1 %
    study = sim.refinement_study(sim.XYZWaveform(B=0.2, alpha=0.5), [0.0, 1.5, 3.0],
                                 factors=(1.0, 1.5))
    assert study["n_force"] == [136, 276]
    assert study["dU_max"][0] < 0.03 and study["dOmega_max"][0] < 0.03
    assert study["dU_mean"][0] < 0.01 and study["dOmega_mean"][0] < 0.01
    assert study["dU_max"][-1] == 0.0


@pytest.mark.slow
def test_converges_under_refinement_slow():
    # default, ×1.5, ×2 against ×3 (984 force points): the changes shrink towards the finest
    ph = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    for wf in (sim.XYZWaveform(B=0.2, alpha=0.5), sim.KappaWaveform(kappa0=0.3, tau=2.0)):
        st = sim.refinement_study(wf, ph, factors=(1.0, 1.5, 2.0, 3.0))
        assert st["dU_mean"][2] < st["dU_mean"][0] and st["dOmega_mean"][2] < st["dOmega_mean"][0]
        assert st["dU_max"][2] < st["dU_max"][0] and st["dOmega_max"][2] < st["dOmega_max"][0]
        assert np.all(st["dU_mean"][:3] < 0.01) and np.all(st["dOmega_mean"][:3] < 0.005)


def test_user_waveform_example_runs(capsys):
    import runpy
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "user_waveform.py"
    runpy.run_path(str(path), run_name="__main__")
    out = capsys.readouterr().out
    assert "swimming speed" in out
    err = float(out.split("max error")[1].split()[0])
    assert err < 1e-8


def test_half_beat_symmetry_halves_the_solves_and_matches_solving():
    # B = 0: the shape half a beat later is the rotation by pi about xi3, so velocities() solves
    # only the first half of an even phase set; the rest must equal real solves
    wf = sim.XYZWaveform(B=0, alpha=0.6)
    solver = sim.MobilitySolver(wf)
    ph = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    calls = []
    orig = solver._solve_phases
    solver._solve_phases = lambda t, *a, **k: calls.extend(t) or orig(t, *a, **k)
    U, Om = solver.velocities(ph)
    assert len(calls) == 4
    for m in (4, 5, 7):
        bv = solver.solve(ph[m])
        assert np.allclose(U[m], bv.U, rtol=0, atol=1e-12 * np.abs(U).max())
        assert np.allclose(Om[m], bv.Omega, rtol=0, atol=1e-12 * np.abs(Om).max())
    # an asymmetric beat has no such symmetry: every phase is solved
    assert sim.XYZWaveform(B=0.1, alpha=0.6).half_beat_symmetry() is None


@pytest.mark.parametrize("layout", ["default", "nearest", "legacy"])
def test_head_resistance_of_every_layout(layout):
    # the scalene human head at eps = 0.25/45: every layout's nearest-neighbour resistance sits a
    # few per cent above the exact ellipsoid (the regularisation thickens the body), as NEAREST's
    head = Head()
    disc = {"default": Discretisation(), "nearest": Discretisation.nearest(),
            "legacy": Discretisation.legacy()}[layout]
    drag, rot = ellipsoid_resistance(head.a1, head.a2, head.a3)
    R = sim.resistance_matrix(head, disc)
    e_tr, e_rot = np.diag(R)[:3] / drag - 1, np.diag(R)[3:] / rot - 1
    assert np.all((0.02 < e_tr) & (e_tr < 0.07)), e_tr
    assert np.all((0.08 < e_rot) & (e_rot < 0.2)), e_rot
    assert np.allclose(R, R.T, atol=1e-6 * np.abs(R).max())  # reciprocal
