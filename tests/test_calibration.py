"""Calibration of psi, dT_rot and the asymmetry test on held-out simulated cells (made here, off the grid).

Fast tests: noise-free psi at non-integer samples per beat, a small coverage check, the
reference distribution of the symmetric-beat test (stand-in table), family weights, e3-only
tracks. The acceptance figures over 3-20 samples per beat are ``@pytest.mark.slow``.
"""
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from spermtrack import lut
from spermtrack.lut import calibrate as cal
from spermtrack.observables.error_model import ErrorModel, fit_error_model, load_error_model
from spermtrack.lut.infer import best_family
from spermtrack.lut.synthetic import simulate
from _lut_helpers import synthetic_observables

needs_lut = pytest.mark.skipif(not lut.default_lut_path().exists(), reason="default LUT not built yet")

# off-grid cells, including the hard case: an asymmetric xyz beat with small alpha, whose xi3 passes
# close to the precession axis within the beat (a kinked tilt-angle curve)
CELLS = [dict(track_id="xa", model="xyz", k=2 * np.pi, asymmetry=0.217, out_of_plane=0.055),
         dict(track_id="xs", model="xyz", k=2 * np.pi, asymmetry=0.0, out_of_plane=0.31),
         dict(track_id="ka", model="kappa", k=2 * np.pi, asymmetry=0.35, out_of_plane=4.2),
         dict(track_id="ks", model="kappa", k=2 * np.pi, asymmetry=0.0, out_of_plane=0.29)]


@pytest.fixture(scope="module")
def sims():
    return simulate(CELLS)


@pytest.fixture(scope="module")
def table():
    grids = [lut.Grid("xyz", k=2 * np.pi, B=np.linspace(0, .5, 11), alpha=np.geomspace(1e-3, 1, 25))]
    return lut.build(grids, output=None, workers=1, point_function="_lut_helpers:standin_point", progress=False)


@needs_lut
@pytest.mark.parametrize("spb", [3.5, 4.5, 6.4])
def test_noise_free_psi_at_non_integer_samples_per_beat(sims, spb):
    """Acceptance: noise-free psi within 0.05 deg of exact at 3.5, 4.5 and 6.4 samples per beat."""
    cond = pd.DataFrame({"spb": [spb], "sigma_deg": 0.0, "duration_s": 6.0, "beat_hz": 10.0, "noise_pos_um": 0.0,
                         "seed": 3})
    rec = cal.run(CELLS, sims, cond, lut.load(), n_boot=0, infer=False)
    assert (rec.status == "ok").all()
    for k in cal.PSI:
        err = (rec[k] - rec["exact_" + k]).abs()
        assert err.max() < 0.05, (k, err.to_numpy())
    assert np.allclose(rec.dT_rot_beats, rec.exact_dT_rot_beats, rtol=1e-6)


@needs_lut
def test_psi_intervals_cover_at_few_samples_per_beat(sims):
    """90 % psi intervals cover near 90 % at 3-6 samples per beat (small fast version of the acceptance)."""
    rng = np.random.default_rng(5)
    cond = cal.random_conditions(8, rng, spb=(3.0, 6.0), duration_s=(4.0, 8.0))
    rec = cal.run(CELLS, sims, cond, lut.load(), n_boot=100, infer=False)
    hits = np.concatenate([((rec[k + "_lo"] <= rec["exact_" + k]) & (rec["exact_" + k] <= rec[k + "_hi"])).to_numpy()
                           for k in cal.PSI])
    assert 0.78 <= hits.mean() <= 0.99, hits.mean()
    z = np.concatenate([((rec[k] - rec["exact_" + k]) / rec[k + "_se"]).to_numpy() for k in cal.PSI])
    assert 0.7 < np.std(z) < 1.4  # standard errors match the spread of the errors
    # and so does the rotation period's (it was ~20x too small with whole-sample lags)
    zt = (rec.dT_rot_beats - rec.exact_dT_rot_beats) / rec.dT_rot_beats_se
    assert 0.6 < np.std(zt) < 1.6, np.std(zt)


def test_symmetric_test_reference_distribution_by_simulation(table, rng):
    """p_symmetric of symmetric beats is uniform (simulated reference), so the false-positive rate is the level."""
    obs = synthetic_observables([(0.0, 0.2)] * 150, se=(0.5, 0.5, 0.5), rng=rng, dT_rot=False)
    res = lut.infer(obs, table, n_null=400)
    p = res.p_symmetric.to_numpy()
    assert (res.verdict == "asymmetric").mean() <= 0.03
    # the mixture over the sign of xi1 makes LR = 0 common (p = 1 is an atom); below the atom p is uniform
    for q in (0.05, 0.1):
        assert abs((p <= q).mean() - q) < 0.06, (q, (p <= q).mean())
    assert (p <= 0.5).mean() <= 0.56
    # and the mixture is not clipped: the goodness-of-fit chi2 (1 degree of freedom) is chi2-distributed
    assert (res.chi2_min > 0).all()
    assert stats.kstest(res.chi2_min, stats.chi2(1).cdf).pvalue > 1e-3


def test_power_with_simulated_reference(table, rng):
    obs = synthetic_observables([(0.1, 0.2)] * 30, se=(0.5, 0.5, 0.5), rng=rng, dT_rot=False)
    res = lut.infer(obs, table)
    assert (res.verdict == "asymmetric").mean() >= 0.9


def test_family_weights_and_best_family(rng):
    grids = [lut.Grid("xyz", k=k, B=np.linspace(0, .5, 11), alpha=np.geomspace(1e-3, 1, 25)) for k in (np.pi, 2 * np.pi)]
    t2 = lut.build(grids, output=None, workers=1, point_function="_lut_helpers:standin_point", progress=False)
    obs = synthetic_observables([(0.2, 0.3), (0.1, 0.05)], se=(0.3, 0.3, 0.3), rng=rng)
    res = lut.infer(obs, t2)
    w = res.groupby("track_id").family_weight.sum()
    assert np.allclose(w, 1.0)
    # the generating family (k = 2 pi) carries the weight; best_model and best_family follow the weights
    assert (res.loc[res.model == "xyz-k2pi", "family_weight"] > 0.9).all()
    best = best_family(res)
    assert list(best.track_id) == ["t0", "t1"] and (best.model == "xyz-k2pi").all()
    assert res.loc[res.best_model, "model"].tolist() == ["xyz-k2pi", "xyz-k2pi"]


def test_error_model_round_trip_and_fit(tmp_path):
    rng = np.random.default_rng(0)
    rec = pd.DataFrame({"obs": "psi3_deg", "spb": np.r_[np.full(50, 3.2), np.full(50, 10.0)],
                        "err": np.r_[rng.normal(0, 0.2, 50), rng.normal(0, 0.01, 50)], "se": 0.0,
                        "noise_free": True})
    noisy = pd.DataFrame({"obs": "psi3_deg", "spb": 10.0, "err": rng.normal(0, 1.3, 400), "se": 1.0,
                          "noise_free": False})
    em = fit_error_model(pd.concat([rec, noisy]), [3.0, 10.0])
    assert em.sampling["psi3_deg"][0] == pytest.approx(0.2, rel=0.3)
    assert em.se_scale["psi3_deg"][1] == pytest.approx(1.3, rel=0.15)
    # variance = (scale se)^2 + sampling^2, interpolated in log(spb)
    v = em.variance("psi3_deg", 1.0, 10.0)
    assert v == pytest.approx(em.se_scale["psi3_deg"][1] ** 2 + em.sampling["psi3_deg"][1] ** 2)
    em.save(tmp_path / "em.json")
    back = load_error_model(tmp_path / "em.json")
    assert back.variance("psi3_deg", 0.5, 5.0) == pytest.approx(em.variance("psi3_deg", 0.5, 5.0))
    # a duration term: short tracks (few blocks to resample) with a larger spread get a further scale
    short = pd.DataFrame({"obs": "psi3_deg", "spb": 10.0, "err": rng.normal(0, 2.0, 400), "se": 1.0,
                          "noise_free": False, "beats": 20.0})
    long_ = noisy.assign(beats=200.0)
    emb = fit_error_model(pd.concat([rec.assign(beats=100.0), long_, short]), [3.0, 10.0], beats_nodes=[20.0, 200.0])
    g_short, g_long = emb.beats_scale["psi3_deg"]
    assert g_long == pytest.approx(1.0, abs=0.1) and g_short > 1.1
    assert emb.variance("psi3_deg", 1.0, 10.0, n_beats=20.0) > emb.variance("psi3_deg", 1.0, 10.0, n_beats=200.0)
    emb.save(tmp_path / "emb.json")
    assert load_error_model(tmp_path / "emb.json").beats_scale == emb.beats_scale
    shipped = load_error_model()
    assert isinstance(shipped, ErrorModel) and shipped.variance("psi1_deg", 0.0, 3.0) >= 0.0


@needs_lut
def test_e3_only_fast_rotators_no_aliased_out_of_plane(sims):
    """e3 alone: no asymmetry, no use of the (possibly aliased) period; out-of-plane intervals cover the truth."""
    fast = [c for c, s in zip(CELLS, sims) if abs(s.exact["roll_per_beat_deg"]) > 180]
    assert fast, "the cell set has a fast rotator"
    sims_fast = [s for c, s in zip(CELLS, sims) if abs(s.exact["roll_per_beat_deg"]) > 180]
    rng = np.random.default_rng(2)
    cond = cal.random_conditions(6, rng, spb=(5.0, 12.0), duration_s=(5.0, 10.0))
    rec = cal.run(fast, sims_fast, cond, lut.load(), n_boot=100, orientation="e3")
    assert rec.asymmetry.isna().all() and rec.psi1_deg.isna().all()
    assert rec.lut_status.str.contains("dT_rot not used").all()
    covered = (rec.out_of_plane_lo <= rec.out_of_plane_true) & (rec.out_of_plane_true <= rec.out_of_plane_hi)
    assert covered.mean() >= 0.9


@needs_lut
def test_e3_only_interval_includes_a_narrow_island_between_table_nodes():
    """psi3 of a kappa beat is not monotonic in tau and changes by ~1 deg between fine-grid tau nodes
    near tau = 9: the part of the interval there lies between two nodes that are both outside it.
    (A held-out e3-only cell, kappa0 0.31, tau 9.04: the interval ended at tau 3.66 before.)"""
    obs = pd.DataFrame([{"track_id": "c017", "status": "ok", "orientation": "e3", "psi3_deg": 10.338,
                         "psi3_deg_se": 0.175, "beat_frequency_source": "meta", "dT_rot_beats": 1.6,
                         "dT_rot_beats_se": 0.001}])
    res = lut.infer(obs, lut.load(), models="kappa").iloc[0]
    assert res.out_of_plane_lo <= 9.04 <= res.out_of_plane_hi, (res.out_of_plane_lo, res.out_of_plane_hi)
    assert res.out_of_plane_hi < 10.5  # and not everything: psi3 falls steeply beyond


@pytest.mark.slow
@needs_lut
def test_acceptance_coverage_fpr_power():
    """Acceptance: 3-20 samples/beat, random cells and conditions: 90 % intervals cover 85-95 % per band
    (within two binomial standard errors of the band's number of tracks), FPR <= 2 % at alpha 0.01 (same
    tolerance);
    power >= 0.9 at B = 0.1, sigma 3 deg, 10 s, >= 5 samples/beat."""
    rng = np.random.default_rng(21)
    table = lut.load()
    cells = cal.held_out_cells(24, rng, table)
    sims = simulate(cells)
    rec = cal.run(cells, sims, cal.random_conditions(25, rng), table)
    band = pd.cut(rec.spb, cal.SPB_BANDS, right=False)
    for _, g in rec.groupby(band, observed=True):
        for k in cal.PSI:
            ok = g[k + "_lo"].notna()
            c = ((g[k + "_lo"] <= g["exact_" + k]) & (g["exact_" + k] <= g[k + "_hi"]))[ok]
            tol = 2 * np.sqrt(0.09 / max(len(c), 1))
            assert 0.85 - tol <= c.mean() <= 0.95 + tol, (k, c.mean(), len(c))
        for model in ("xyz", "kappa"):
            s = g[(g.model == model) & g.asymmetry_lo.notna()]
            c = (s.asymmetry_lo - 1e-9 <= s.asymmetry_true) & (s.asymmetry_true <= s.asymmetry_hi + 1e-9)
            tol = 2 * np.sqrt(0.09 / max(len(c), 1))
            assert 0.85 - tol <= c.mean() <= 0.95 + tol, (model, c.mean(), len(c))
    sym = rec[rec.asymmetry_true == 0]
    fpr = (sym.p_symmetric < 0.01).mean()  # was 8/300 = 2.7 % with this seed before the profile and reference fixes
    assert fpr <= 0.02 + 2 * np.sqrt(0.02 * 0.98 / len(sym)), fpr
    cond = pd.DataFrame({"spb": [5.0, 7.3, 11.0], "sigma_deg": 3.0, "duration_s": 10.0, "beat_hz": 10.0,
                         "noise_pos_um": 0.2, "seed": [1, 2, 3]})
    pw_cells = [dict(track_id=f"p{i}", model="xyz", k=2 * np.pi, asymmetry=0.1, out_of_plane=float(o))
                for i, o in enumerate(np.geomspace(0.05, 0.8, 8))]
    pw = cal.run(pw_cells, simulate(pw_cells), cond, table)
    print(f"\nacceptance (seed 21): FPR {int((sym.p_symmetric < 0.01).sum())}/{len(sym)}, power at B = 0.1 "
          f"{int((pw.p_symmetric < 0.01).sum())}/{len(pw)}\n{cal.coverage_table(rec).to_string()}")
    assert (pw.p_symmetric < 0.01).mean() >= 0.9
