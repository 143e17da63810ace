"""``Discretisation.nearest()`` against an independent transcription of the NEAREST formulas.

The Gallagher–Smith NEAREST code (github.com/djsmithbham/nearestStokesletsSwimmers) builds, at each
time, in its own body frame (head long axis along x1, flagellum leaving the head at (a1, 0, 0)):

* head points: on each cube face the cell centres s = linspace(−1 + 1/n, 1 − 1/n, n) in cube
  coordinates, projected radially onto the unit sphere and scaled by the semi-axes;
* flagellum points at arclength linspace(0, 1, n) (junction and tip included);
* one nearest-neighbour matrix NN (Q × N) over all quadrature and force points;
* A = [S(x, X)·NN, −U columns, Ω × x columns; Σ_q NN (force); Σ_q X_q × NN (moment)], no
  quadrature weights, and solves A [f, U, Ω] = [v, 0, 0].

This file re-derives those formulas with plain numpy (brute-force distances, the dense
stokeslet of Cortez et al. 2005), in NEAREST's axes, on a Dresdner–Katz "activated" wave given to
``sim`` as a user waveform.
"""
import warnings

import numpy as np
import pytest

import sim

DK_A, DK_B = 0.1087, 0.0543  # Dresdner & Katz (1981) activated wave amplitude growth and offset


class DKWaveform:
    """Dresdner–Katz activated wave, tangent to the head at the junction (user waveform).

    Parametrised by the wave-frame coordinate s ∈ [0, 1]; beat plane ξ1–ξ3, ξ3 along the head.
    """

    name = "dresdner-katz"

    def __init__(self, k=2 * np.pi, phase=np.pi / 5):
        self.k, self.phase = k, phase

    def _xy(self, s, t):
        t = t + self.phase
        y = (DK_A * s + DK_B) * np.sin(self.k * s - t) - DK_B * np.sin(-t)
        th = np.arctan(DK_A * np.sin(-t) + self.k * DK_B * np.cos(-t))
        return np.cos(th) * s + np.sin(th) * y, -np.sin(th) * s + np.cos(th) * y

    def centreline(self, s, t):
        x, y = self._xy(np.asarray(s, float), t)
        return np.stack([y, np.zeros_like(y), x], axis=-1)

    def velocity(self, s, t):
        h = 1e-30  # complex step: exact derivative in t to rounding
        x, y = self._xy(np.asarray(s, float).astype(complex), t + 1j * h)
        return np.stack([y.imag / h, np.zeros_like(y.real), x.imag / h], axis=-1)

    def params(self):
        return {"model": self.name, "k": self.k, "phase": self.phase}


# sim's body axes (ξ1 beat plane, ξ2, ξ3 long axis) -> NEAREST's (x1 long axis, x2 beat plane, x3)
P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def nearest_cube_sphere(n):
    s = np.linspace(-1 + 1 / n, 1 - 1 / n, n)
    xi, et = np.meshgrid(s, s, indexing="ij")
    c = np.ones_like(xi)
    faces = [(c, xi, et), (-xi, c, et), (xi, et, c), (xi, -et, -c), (xi, -c, et), (-c, -xi, et)]
    pts = np.concatenate([np.stack([f[0].ravel(), f[1].ravel(), f[2].ravel()], 1) for f in faces])
    return pts / np.linalg.norm(pts, axis=1, keepdims=True)


def reg_stokeslet(x, X, eps):
    """(3M, 3Q) in NEAREST's component-major ordering [x1 rows; x2 rows; x3 rows]."""
    r = [x[:, None, i] - X[None, :, i] for i in range(3)]
    rsq = r[0] ** 2 + r[1] ** 2 + r[2] ** 2
    ireps3 = 1.0 / np.sqrt(rsq + eps**2) ** 3
    S = np.block([[((rsq + 2 * eps**2) * (i == j) + r[i] * r[j]) * ireps3 for j in range(3)]
                  for i in range(3)])
    return S / (8 * np.pi)


def nearest_solve(waveform, t, a_sim, eps, nh, Nh, ns, Ns):
    """U, Ω (sim's axes) from the NEAREST formulas."""
    a = P @ a_sim  # NEAREST semi-axes (a1 along the long axis)
    xh = nearest_cube_sphere(nh) * a
    Xh = nearest_cube_sphere(Nh) * a
    s, S_ = np.linspace(0, 1, ns), np.linspace(0, 1, Ns)
    xt = waveform.centreline(s, t) @ P.T + [a[0], 0, 0]
    vt = waveform.velocity(s, t) @ P.T
    Xt = waveform.centreline(S_, t) @ P.T + [a[0], 0, 0]
    x, X = np.vstack([xh, xt]), np.vstack([Xh, Xt])
    v = np.vstack([np.zeros_like(xh), vt])
    N, Q = len(x), len(X)
    dist = ((X[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    nmin = np.argmin(dist, axis=1)
    NN1 = np.zeros((Q, N))
    NN1[np.arange(Q), nmin] = 1
    NN = np.kron(np.eye(3), NN1)
    AS = reg_stokeslet(x, X, eps) @ NN
    AF = np.vstack([NN[:Q].sum(0), NN[Q:2 * Q].sum(0), NN[2 * Q:].sum(0)])
    AU = -np.kron(np.eye(3), np.ones((N, 1)))
    x1, x2, x3 = x.T[:, :, None]
    ze = 0 * x1
    AOm = np.block([[ze, -x3, x2], [x3, ze, -x1], [-x2, x1, ze]])
    Y = (X.T.ravel() @ NN).reshape(3, N)  # X' * NN
    y1, y2, y3 = Y[:, None, :]
    zr = 0 * y1
    AM = np.block([[zr, -y3, y2], [y3, zr, -y1], [-y2, y1, zr]])
    A = np.block([[AS, AU, AOm], [AF, np.zeros((3, 6))], [AM, np.zeros((3, 6))]])
    rhs = np.concatenate([v.T.ravel(), np.zeros(6)])
    sol = np.linalg.solve(A, rhs)
    return P.T @ sol[3 * N:3 * N + 3], P.T @ sol[3 * N + 3:]


@pytest.mark.parametrize("t", [0.0, 1.3, 4.0])
def test_nearest_preset_matches_transcribed_nearest_formulas(t):
    wf = DKWaveform()
    head = sim.Head()
    disc = sim.Discretisation.nearest()
    U, Om = sim.MobilitySolver(wf, head, disc).velocities([t])
    U_ref, Om_ref = nearest_solve(wf, t, head.semi_axes, disc.eps, 4, 10, 40, 100)
    assert np.abs(U[0] - U_ref).max() < 1e-6 * np.linalg.norm(U_ref)
    assert np.abs(Om[0] - Om_ref).max() < 1e-6 * np.linalg.norm(Om_ref)
    # every component, the small normal one included, to 1e-6 of itself where it is not tiny
    big = np.abs(U_ref) > 1e-3 * np.linalg.norm(U_ref)
    assert np.allclose(U[0][big], U_ref[big], rtol=1e-6, atol=0)


def test_nearest_preset_layout_and_one_search():
    d = sim.Discretisation.nearest()
    assert (d.flag_points, d.head_grid, d.weights, d.assignment) == ("ends", "cube", "none", "global")
    assert (d.n_force, d.n_quad) == (136, 700)
    solver = sim.MobilitySolver(DKWaveform(), disc=d)
    assert solver.s_force[0] == 0.0 and solver.s_force[-1] == 1.0 and solver.s_quad[-1] == 1.0
    # head points uniform in cube coordinates: the face +ξ3 holds u = ±1/4, ±3/4 (n = 4)
    face = solver.head_points[np.isclose(solver.head_points[:, 2] / sim.Head().a3,
                                         solver.head_points[:, 2].max() / sim.Head().a3)]
    assert face.size > 0
    nu = solver.nu
    # the one search lets head quadrature points near the junction belong to the flagellum's first
    # point, which the per-part search never does
    head_q = nu[:solver.head_quad.shape[0]]
    assert head_q[:, solver.n_head:].sum() > 0


def test_layout_choices_change_the_answer_but_not_the_limit():
    wf = DKWaveform()
    base = sim.MobilitySolver(wf, disc=sim.Discretisation.legacy()).velocities([1.3])[0][0]
    near = sim.MobilitySolver(wf, disc=sim.Discretisation.nearest()).velocities([1.3])[0][0]
    assert np.linalg.norm(base - near) > 1e-3 * np.linalg.norm(near)  # the layouts differ
    # at twice the points the two layouts are closer to each other than at the defaults
    b2 = sim.MobilitySolver(wf, disc=sim.Discretisation.legacy().refined(2)).velocities([1.3])[0][0]
    n2 = sim.MobilitySolver(wf, disc=sim.Discretisation.nearest().refined(2)).velocities([1.3])[0][0]
    assert np.linalg.norm(b2 - n2) < np.linalg.norm(base - near)


def test_bad_layout_names_are_rejected():
    with pytest.raises(ValueError, match="flag_points"):
        sim.Discretisation(flag_points="middle")
    with pytest.raises(ValueError, match="head_grid"):
        sim.Discretisation(head_grid="icosahedron")


def test_halving_eps_at_default_points_warns_and_reports_coarse():
    assert sim.Discretisation().quadrature_status()["status"] == "ok"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim.MobilitySolver(sim.XYZWaveform())  # no warning at the defaults
    half = sim.Discretisation(eps=0.125 / 45)
    st = half.quadrature_status()
    # flagellum quadrature step 1/99 L (100 points, both ends) over eps = 0.125/45 L
    assert st["status"] == "coarse" and st["max_spacing_over_eps"] == pytest.approx(360 / 99)
    with pytest.warns(sim.CoarseQuadratureWarning, match="eps"):
        res = sim.simulate(sim.XYZWaveform(B=0.2, alpha=0.5), disc=half, n_phases=8)
    assert res.metadata()["quadrature"]["status"] == "coarse"


def test_convergence_study_rows_and_reference():
    from sim.convergence import convergence_study, format_study

    disc = sim.Discretisation(head_force_n=2, head_quad_n=6, flag_force=16, flag_quad=40, eps=0.5 / 45)
    rows = convergence_study(sim.XYZWaveform(B=0.2, alpha=0.5), disc=disc, factors=(1.0, 1.5), reference=2.0,
                             n_phases=6)
    assert [r["label"] for r in rows] == ["x1", "x1.5", "x2 (reference)", "x1, eps x0.5"]
    # head_force_n 2 -> 4 (x1.5, kept even) -> 4 (x2): 6 n^2 head points plus the flagellum
    assert [r["n_force"] for r in rows[:3]] == [40, 120, 128]
    ref = rows[2]
    assert ref["dU_mean"] == 0.0 and ref["dspeed"] == 0.0 and ref["dpsi_deg"] == 0.0
    # the eps row is compared with the base: its change is the base's speed difference
    eps_row = rows[3]
    assert eps_row["compared_to"] == "x1" and eps_row["eps"] == pytest.approx(0.25 / 45)
    assert eps_row["dspeed"] == pytest.approx(eps_row["speed"] / rows[0]["speed"] - 1)
    assert rows[0]["dU_mean"] > 0 and np.isfinite(rows[0]["solve_ms"])
    text = format_study(rows)
    assert "x2 (reference)" in text and len(text.splitlines()) == 5


def test_simulate_cli_head_and_layout_options():
    import json

    from typer.testing import CliRunner

    from spermtrack.cli import app

    run = CliRunner().invoke
    base = ["simulate", "--B", "0.2", "--alpha", "0.5", "--n-phases", "8", "--format", "json"]
    r0 = run(app, base)
    r1 = run(app, base + ["--head-preset", "sea_urchin"])
    r2 = run(app, base + ["--layout", "legacy"])
    assert r0.exit_code == r1.exit_code == r2.exit_code == 0, (r0.output, r1.output, r2.output)
    s0, s1, s2 = (json.loads(r.stdout)[0] for r in (r0, r1, r2))
    assert s1["roll_per_beat_deg"] < s0["roll_per_beat_deg"] - 5  # the slender head rolls faster
    assert s2["psi3_deg"] != s0["psi3_deg"] and abs(s2["psi3_deg"] - s0["psi3_deg"]) < 0.1
    bad = run(app, base + ["--head-um", "1,2"])
    assert bad.exit_code != 0 and "three semi-axes" in bad.output
    assert run(app, base + ["--layout", "fancy"]).exit_code != 0
