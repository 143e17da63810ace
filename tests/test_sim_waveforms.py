"""Waveforms : shapes, arclength, material velocities, symmetries."""
import numpy as np
import pytest
from scipy.integrate import quad

import sim
from sim.waveforms import KappaWaveform, Waveform, XYZWaveform

S = np.linspace(0.0, 1.0, 41)
PHASES = (0.0, 0.9, 2.5, 4.4)


def fd_time(f, s, t, h):
    """6th-order central finite difference of f(s, t) in t."""
    c = np.array([-1, 9, -45, 0, 45, -9, 1]) / 60.0
    return sum(ci * f(s, t + (i - 3) * h) for i, ci in enumerate(c)) / h


def curve_length(wf, t, zmax):
    return quad(lambda z: wf._speed(np.array([z]), t)[0], 0.0, zmax, epsabs=1e-14,
                epsrel=1e-13, limit=200)[0]


@pytest.mark.parametrize("k", [np.pi, 2 * np.pi, 3 * np.pi])
@pytest.mark.parametrize("B,alpha", [(0.0, 0.0), (0.3, 0.5), (0.5, 1.0)])
def test_xyz_cut_at_unit_arclength(k, B, alpha):
    wf = XYZWaveform(k=k, B=B, alpha=alpha)
    for t in PHASES:
        zeta = wf.zeta_of_s(S, t)
        # an independent adaptive quadrature of |dr/dζ| reproduces every arclength
        assert curve_length(wf, t, zeta[-1]) == pytest.approx(1.0, abs=1e-12)
        assert curve_length(wf, t, zeta[17]) == pytest.approx(S[17], abs=1e-12)
        assert zeta[-1] < 1.0  # a bent flagellum of unit length ends before ζ = 1
        # and the polyline length through densely sampled points converges to 1
        x = wf.centreline(np.linspace(0, 1, 4001), t)
        assert np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("convention", ["arclength", "zeta"])
@pytest.mark.parametrize("k", [np.pi, 3 * np.pi])
def test_xyz_velocity_matches_finite_differences(convention, k):
    wf = XYZWaveform(k=k, B=0.25, alpha=0.7, length_convention=convention)
    for t in PHASES:
        fd = fd_time(wf.centreline, S, t, 1e-2)
        v = wf.velocity(S, t)
        assert np.max(np.abs(v - fd)) < 1e-10 * np.max(np.abs(v)) + 1e-12


def test_xyz_arclength_velocity_is_inextensible_and_differs_from_fixed_zeta():
    wf = XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.6)
    s = np.linspace(0, 1, 2001)
    t = 1.3
    x, v = wf.centreline(s, t), wf.velocity(s, t)
    # inextensibility: the tangent component of ∂v/∂s vanishes (|∂x/∂s| = 1 at all times)
    tangent = np.gradient(x, s, axis=0, edge_order=2)
    dv = np.gradient(v, s, axis=0, edge_order=2)
    assert np.max(np.abs(np.sum(tangent * dv, axis=1))) < 1e-5
    assert np.allclose(np.linalg.norm(tangent, axis=1), 1.0, atol=1e-6)
    # the cut point slides along the curve: ξ3-velocity is nonzero (zero at fixed ζ)
    assert np.max(np.abs(v[:, 2])) > 1e-3
    vz = XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.6, length_convention="zeta").velocity(s, t)
    assert np.max(np.abs(vz[:, 2])) == 0.0


def test_xyz_zeta_convention_is_the_formula_and_longer_than_one():
    wf = XYZWaveform(k=2 * np.pi, B=0.1, alpha=0.5, length_convention="zeta")
    t = 0.4
    x = wf.centreline(S, t)
    phi = 2 * np.pi * S - t
    assert np.allclose(x[:, 0], 0.2 * S * (np.cos(phi) + 0.1), atol=1e-15)
    assert np.allclose(x[:, 1], -0.5 * 0.2 * S * np.sin(phi), atol=1e-15)
    assert np.allclose(x[:, 2], S)
    assert curve_length(wf, t, 1.0) > 1.01


def test_xyz_junction_fixed_periodic_and_half_beat_symmetric():
    wf = XYZWaveform(k=2 * np.pi, B=0.0, alpha=0.8)
    for t in PHASES:
        assert np.allclose(wf.centreline(np.array([0.0]), t), 0.0)
        assert np.allclose(wf.velocity(np.array([0.0]), t), 0.0)
        assert np.allclose(wf.centreline(S, t + 2 * np.pi), wf.centreline(S, t), atol=1e-13)
        # B = 0: half a beat later the shape is rotated by π about ξ3
        assert np.allclose(wf.centreline(S, t + np.pi), wf.centreline(S, t) * [-1, -1, 1],
                           atol=1e-13)
    # planar beat lies in the ξ1–ξ3 plane
    assert np.all(XYZWaveform(alpha=0.0, B=0.3).centreline(S, 1.0)[:, 1] == 0.0)


def test_kappa_spectral_matches_direct_integration_and_fd_velocity():
    wf = KappaWaveform(kappa0=0.4, tau=3.0)
    for t in PHASES:
        assert np.max(np.abs(wf.centreline(S, t) - wf.integrate(S, t))) < 1e-11
        fd = fd_time(wf.integrate, S, t, 2e-2)
        v = wf.velocity(S, t)
        assert np.max(np.abs(v - fd)) < 1e-9 * np.max(np.abs(v))


def test_kappa_frenet_serret_geometry():
    wf = KappaWaveform(kappa0=0.3, tau=0.0)
    s = np.linspace(0, 1, 4001)
    t = 0.8
    x = wf.integrate(s, t)
    d1 = np.gradient(x, s, axis=0, edge_order=2)
    d2 = np.gradient(d1, s, axis=0, edge_order=2)
    assert np.allclose(np.linalg.norm(d1, axis=1), 1.0, atol=1e-6)  # unit speed: s is arclength
    assert np.allclose(d1[0], [0, 0, 1], atol=1e-6)                 # leaves the head along +ξ3
    # planar (τ = 0) in the ξ1–ξ3 plane, with signed curvature κ0 + cos(ks − t) about e2
    assert np.max(np.abs(x[:, 1])) < 1e-13
    signed = d1[:, 2] * d2[:, 0] - d1[:, 0] * d2[:, 2]
    inner = slice(5, -5)
    assert np.allclose(signed[inner], wf.curvature(s, t)[inner], atol=1e-4)
    # N(0) = e1: the flagellum first bends towards +ξ1 where κ(0, t) > 0
    assert wf.curvature(0.0, t) > 0 and d2[1, 0] > 0


def test_kappa_torsion_is_nonplanar_and_junction_fixed():
    wf = KappaWaveform(kappa0=0.0, tau=5.0)
    x = wf.centreline(S, 0.3)
    assert np.max(np.abs(x[:, 1])) > 1e-3
    assert np.allclose(x[0], 0.0) and np.allclose(wf.velocity(S[:1], 0.3), 0.0, atol=1e-13)


def test_kappa_is_small_amplitude():
    # planar tangent angle θ(s, t) = ∫κ ds = κ0 s + [sin(ks − t) + sin t]/k: the beat part peaks
    # at 2/k rad (18.2° for k = 2π, the model's "up to ~18°"), the bias adds κ0 at the tip
    s = np.linspace(0, 1, 501)
    for kappa0 in (0.0, 0.6):
        wf = KappaWaveform(kappa0=kappa0, tau=0.0)
        for t in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            d1 = np.gradient(wf.centreline(s, t), s, axis=0, edge_order=2)
            theta = np.arctan2(d1[:, 0], d1[:, 2])
            expected = kappa0 * s + (np.sin(2 * np.pi * s - t) + np.sin(t)) / (2 * np.pi)
            assert np.allclose(theta, expected, atol=1e-5)


def test_protocol_params_and_errors():
    for wf in (XYZWaveform(), KappaWaveform()):
        assert isinstance(wf, Waveform)
        p = wf.params()
        assert p["model"] == wf.name
    assert XYZWaveform(length_convention="zeta").params()["length_convention"] == "zeta"
    with pytest.raises(ValueError, match="length_convention"):
        XYZWaveform(length_convention="arc")
    with pytest.raises(ValueError, match="n_phases"):
        KappaWaveform(n_phases=7)
    assert sim.XYZWaveform is XYZWaveform
