"""kappa_swim and path_torsion: the simulator's exact values against the observables estimator.

The estimator (``spermtrack.observables``: Kabsch fit of the sampled head path matched with
itself whole beats later, average path from phase-bin means) is an independent computation
of the same average-path helix, so it checks the simulator's construction (issue 12): in the
kappa-model's planar limit the roll per beat is a fraction of a degree, far from the
+-180 deg branch cut, and both agree to 1e-9 relative at every torsion.
"""
import warnings

import numpy as np
import pytest

import sim
from spermtrack import Tracks
from spermtrack.observables import estimate

TAUS = (0.0, 1e-5, 1e-4, 1e-3, 3e-3, 0.01)


@pytest.fixture(scope="module")
def kappa_sims():
    return {tau: sim.simulate(sim.KappaWaveform(kappa0=0.3, tau=tau)) for tau in TAUS}


def _estimate(s, beats=60, samples_per_beat=20):
    df, meta = s.track_table(beats=beats, samples_per_beat=samples_per_beat)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fewer than one rotation: psi not estimated (path is)
        return estimate(Tracks(df, meta), n_boot=0).iloc[0]


def test_kappa_swim_tends_to_the_planar_value(kappa_sims):
    k0 = kappa_sims[0.0].exact["kappa_swim"]
    assert k0 == pytest.approx(1 / kappa_sims[0.0].exact["average_path_radius"], rel=1e-9)
    for tau in (1e-5, 1e-4):
        assert kappa_sims[tau].exact["kappa_swim"] == pytest.approx(k0, rel=1e-3), tau
    # second order in tau: 1e-5 -> 1e-7 relative, 1e-4 -> 1e-5
    assert abs(kappa_sims[1e-5].exact["kappa_swim"] / k0 - 1) < 1e-6
    assert abs(kappa_sims[1e-4].exact["kappa_swim"] / k0 - 1) < 2e-5
    # torsion linear in tau from 0
    t = np.array([kappa_sims[tau].exact["path_torsion"] for tau in TAUS[1:]])
    np.testing.assert_allclose(t / np.array(TAUS[1:]), 175.07, rtol=2e-3)


@pytest.mark.parametrize("tau", TAUS)
def test_exact_kappa_swim_and_torsion_match_the_estimator(kappa_sims, tau):
    s = kappa_sims[tau]
    ex = s.exact
    # the roll per beat is small: no wrapping is involved in the average path
    assert abs(ex["roll_per_beat_deg"]) < 1.0
    r = _estimate(s)
    assert r["kappa_swim"] == pytest.approx(ex["kappa_swim"], rel=1e-9)
    assert r["average_path_radius"] == pytest.approx(ex["average_path_radius"], rel=1e-9)
    assert r["path_torsion"] == pytest.approx(ex["path_torsion"], rel=1e-8, abs=1e-9)


def test_kappa_swim_change_to_tau_001_is_physical(kappa_sims):
    # from tau = 0 to 0.01 the average path radius drops twenty-fold (the small planar circling
    # turn, 0.12 deg per beat, is matched by the torsion's roll already at tau ~ 1e-3, so the
    # axis tilts towards the head axis) while the curvature rises smoothly by 11.6 %
    ex = {tau: kappa_sims[tau].exact for tau in TAUS}
    k = np.array([ex[tau]["kappa_swim"] for tau in TAUS])
    assert np.all(np.diff(k) > 0)
    assert k[-1] / k[0] - 1 == pytest.approx(0.1164, abs=2e-3)
    assert ex[0.0]["average_path_radius"] / ex[0.01]["average_path_radius"] == pytest.approx(21.2, rel=0.01)
    assert ex[0.01]["psi3_deg"] == pytest.approx(15.3, abs=0.1)


@pytest.mark.parametrize("wf", [sim.XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.5),
                                sim.XYZWaveform(k=2 * np.pi, B=0.3, alpha=1.0),
                                sim.KappaWaveform(kappa0=0.3, tau=0.5)], ids=["xyz", "xyz-circular", "kappa"])
def test_estimated_path_torsion_matches_the_simulation(wf):
    s = sim.simulate(wf)
    ex = s.exact
    r = _estimate(s, beats=40)
    assert r["status"] == "ok"
    assert r["path_torsion"] == pytest.approx(ex["path_torsion"], rel=1e-6)
    assert r["kappa_swim"] == pytest.approx(ex["kappa_swim"], rel=1e-6)
    # dimensional track: 1/um, the exact value in track units from the sidecar
    df, meta = s.track_table(fps=400, duration_s=3.0, length_um=45.0, beat_hz=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = estimate(Tracks(df, meta), n_boot=20)
    eu = meta["simulation"]["exact_track_units"]
    assert est.attrs["units"]["path_torsion"] == "1/um"
    assert est.iloc[0]["path_torsion"] == pytest.approx(eu["path_torsion"], rel=1e-3)
    assert np.isfinite(est.iloc[0]["path_torsion_se"])


def test_torsion_sign_follows_the_helix_handedness():
    # opposite torsions of the xyz- and kappa-model above: left- and right-handed average paths
    assert sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.5)).exact["path_torsion"] < 0
    assert sim.simulate(sim.KappaWaveform(kappa0=0.3, tau=0.5)).exact["path_torsion"] > 0
    # the estimator's formula: a helix x = (R cos wt, R sin wt, c w t) has torsion c / (R^2 + c^2)
    from spermtrack.observables.path import swim_curvature_torsion

    k, t = swim_curvature_torsion([2.0, 2.0, 2.0, 1.0], [2 * np.pi * 1.5, -2 * np.pi * 1.5, 0.0, np.inf],
                                  [1.0, -1.0, 1.0, 1.0], [False, False, False, False])
    np.testing.assert_allclose(k, [2 / 6.25, 2 / 6.25, 0.5, 0.0])
    np.testing.assert_allclose(t, [1.5 / 6.25, 1.5 / 6.25, 0.0, 0.0])
    k, t = swim_curvature_torsion([2.0], [2 * np.pi * 1.5], [-1.0], [False])
    assert t[0] == pytest.approx(-1.5 / 6.25)
    k, t = swim_curvature_torsion([2.0], [1.0], [1.0], [True])
    assert k[0] == 0.0 and t[0] == 0.0
