"""Inference mathematics, on a stand-in table (analytic observables of (asymmetry, out-of-plane))."""
import numpy as np
import pytest

from spermtrack import lut
from _lut_helpers import synthetic_observables

STANDIN = "_lut_helpers:standin_point"


@pytest.fixture(scope="module")
def table():
    grids = [lut.Grid("xyz", k=k, B=np.linspace(0, .5, 11), alpha=np.geomspace(1e-3, 1, 25)) for k in (np.pi, 2 * np.pi)]
    grids.append(lut.Grid("kappa", kappa0=np.linspace(0, .6, 11), tau=np.geomspace(1e-3, 20, 25)))
    return lut.build(grids, output=None, workers=1, point_function=STANDIN, progress=False)


OFF_GRID = [(0.0, 0.37), (0.07, 0.013), (0.13, 0.21), (0.27, 0.0042), (0.38, 0.66), (0.46, 0.088)]


@pytest.mark.parametrize("use_rot", [True, False])
def test_noise_free_off_grid_recovery(table, use_rot):
    # exact observables with a small stated error (there is no fixed 0.25 deg floor any more: with se = 0
    # the intervals would shrink to the table's interpolation error)
    obs = synthetic_observables(OFF_GRID, se=(0.05, 0.05, 0.05), dT_rot=use_rot)
    res = lut.infer(obs, table, models="xyz-k2pi")
    B, alpha = np.array(OFF_GRID).T
    assert np.all(np.abs(res.asymmetry - B) < 0.02)
    assert np.all(np.abs(res.out_of_plane / alpha - 1) < 0.10)
    assert (res.lut_status.str.startswith("ok")).all()
    assert res.observables_used.iloc[0] == ("|psi1-90|,psi2,psi3,dT_rot" if use_rot else "|psi1-90|,psi2,psi3")
    # intervals contain the truth and the estimate
    assert np.all((res.asymmetry_lo <= B + 1e-9) & (B <= res.asymmetry_hi + 1e-9))
    assert np.all((res.out_of_plane_lo <= res.out_of_plane) & (res.out_of_plane <= res.out_of_plane_hi))


def test_kappa_family_recovery(table):
    truth = [(0.1, 0.05), (0.45, 3.3)]
    obs = synthetic_observables([(a * 0.5 / 0.6 * 0 + a, t) for a, t in truth], model="kappa", se=(0, 0, 0))
    res = lut.infer(obs, table, models="kappa")
    assert np.allclose(res.asymmetry, [0.1, 0.45], atol=0.02)
    assert np.allclose(res.out_of_plane / np.array([0.05, 3.3]), 1, atol=0.1)
    assert (res.asymmetry_param == "kappa0").all() and (res.out_of_plane_param == "tau").all()


def test_unknown_xi1_sign_gives_the_same_answer_for_flipped_data(table):
    obs = synthetic_observables(OFF_GRID, se=(0.5, 0.5, 0.5))
    flipped = synthetic_observables(OFF_GRID, se=(0.5, 0.5, 0.5), flip=True)
    a = lut.infer(obs, table, models="xyz-k2pi")
    b = lut.infer(flipped, table, models="xyz-k2pi")
    for c in ("asymmetry", "asymmetry_lo", "asymmetry_hi", "out_of_plane", "lr_symmetric"):
        assert np.allclose(a[c], b[c], rtol=1e-6, atol=1e-9), c
    # with the sign declared known, flipped data do not fit the table (psi1 > 90 is not in it)
    known = lut.infer(flipped, table, models="xyz-k2pi", xi1_sign="known")
    assert (known.chi2_min.iloc[1:] > 10).all()


def test_interval_coverage_on_noisy_data(table, rng):
    truth = (0.2, 0.15)
    se = (1.0, 1.0, 1.0)
    obs = synthetic_observables([truth] * 200, se=se, rng=rng, dT_rot=False)
    res = lut.infer(obs, table, models="xyz-k2pi", model_sigma_deg=0.0)
    cover = ((res.asymmetry_lo <= truth[0]) & (truth[0] <= res.asymmetry_hi)).mean()
    assert 0.82 <= cover <= 0.97, cover
    assert abs(res.asymmetry.mean() - truth[0]) < 0.01  # nearly unbiased away from the boundary
    width = (res.asymmetry_hi - res.asymmetry_lo).mean()
    wide = lut.infer(synthetic_observables([truth] * 50, se=(3, 3, 3), rng=rng, dT_rot=False), table,
                     models="xyz-k2pi", model_sigma_deg=0.0)
    assert (wide.asymmetry_hi - wide.asymmetry_lo).mean() > 2 * width  # intervals grow with the psi error


def test_verdicts_and_false_alarm_rate(table, rng):
    sym = lut.infer(synthetic_observables([(0.0, 0.2)] * 300, se=(0.5, 0.5, 0.5), rng=rng), table, models="xyz-k2pi")
    # a symmetric beat is called asymmetric at about the test level (1 %), never often
    assert (sym.verdict == "asymmetric").mean() < 0.04
    assert (sym.verdict == "symmetric").mean() > 0.8
    asym = lut.infer(synthetic_observables([(0.3, 0.2)] * 20, se=(0.5, 0.5, 0.5), rng=rng), table, models="xyz-k2pi")
    assert (asym.verdict == "asymmetric").all()
    assert asym.evidence.str.contains("B = 0 rejected").all()
    assert (asym.p_symmetric < 0.01).all()
    vague = lut.infer(synthetic_observables([(0.1, 0.2)] * 5, se=(20, 20, 20), rng=rng), table, models="xyz-k2pi")
    assert (vague.verdict == "undecided").all()
    assert vague.lut_status.str.contains("cannot decide").all()


def test_e3_only_short_tracks_and_off_table_are_reported_not_dropped(table):
    obs = synthetic_observables([(0.2, 0.2), (0.2, 0.2), (0.2, 0.2), (0.2, 0.2)], se=(0.5, 0.5, 0.5))
    obs.loc[0, ["psi1_deg", "psi2_deg", "psi1_deg_se", "psi2_deg_se"]] = np.nan
    obs.loc[0, "orientation"] = "e3"
    obs.loc[1, ["psi1_deg", "psi2_deg", "psi3_deg"]] = np.nan
    obs.loc[1, "status"] = "too short: fewer than one rotation period"
    obs.loc[2, "psi3_deg"] = 89.0  # no xyz waveform has psi3 near 90
    obs.loc[3, ["psi1_deg_se", "psi2_deg_se", "psi3_deg_se"]] = np.nan
    res = lut.infer(obs, table, models="xyz-k2pi")
    assert list(res.track_id) == ["t0", "t1", "t2", "t3"]
    assert "only the head axis (e3) is tracked" in res.lut_status[0] and res.verdict[0] == "undecided"
    assert np.isnan(res.asymmetry[0]) and np.isfinite(res.out_of_plane[0])
    # e3 alone knows the roll per beat only modulo one turn: the (possibly aliased) period is not used
    assert res.observables_used[0] == "psi3" and "dT_rot not used" in res.lut_status[0]
    assert res.lut_status[1] == "cannot decide: too short: fewer than one rotation period"
    assert np.isnan(res.asymmetry[1])
    assert res.lut_status[2].startswith("off the table") and res.verdict[2] == "undecided"
    assert "uncertainty unknown, assumed 3 deg" in res.lut_status[3]


def test_model_selection_and_best_family(table):
    obs = synthetic_observables([(0.2, 0.3)], se=(0.3, 0.3, 0.3))
    res = lut.infer(obs, table)
    assert list(res.model) == ["xyz-kpi", "xyz-k2pi", "kappa"]
    assert res.best_model.sum() == 1 and res.loc[res.best_model, "model"].item() == "xyz-k2pi"
    assert list(lut.infer(obs, table, models="xyz").model) == ["xyz-kpi", "xyz-k2pi"]
    with pytest.raises(ValueError, match="not in the LUT"):
        lut.infer(obs, table, models="xyz-k5pi")


def test_psi_correlations_change_the_likelihood(table):
    obs = synthetic_observables([(0.2, 0.3)], se=(1.0, 1.0, 1.0))
    obs.loc[0, "psi1_deg"] += 1.0
    obs.loc[0, "psi3_deg"] += 1.0
    a = lut.infer(obs, table, models="xyz-k2pi")
    obs.loc[0, "cov_psi1_psi3"] = 0.9
    b = lut.infer(obs, table, models="xyz-k2pi")
    assert not np.isclose(a.chi2_min[0], b.chi2_min[0])


def test_dT_rot_is_used_only_when_the_beat_frequency_is_known(table):
    obs = synthetic_observables([(0.2, 0.3)], se=(0.5, 0.5, 0.5))
    assert lut.infer(obs, table, models="xyz-k2pi").observables_used[0].endswith("dT_rot")
    obs["beat_frequency_source"] = "estimated"
    assert "dT_rot" not in lut.infer(obs, table, models="xyz-k2pi").observables_used[0]
    assert lut.infer(obs, table, models="xyz-k2pi", use_dT_rot=True).observables_used[0].endswith("dT_rot")
    # the period narrows the out-of-plane interval
    a = lut.infer(obs, table, models="xyz-k2pi", use_dT_rot=False)
    b = lut.infer(obs, table, models="xyz-k2pi", use_dT_rot=True)
    assert (b.out_of_plane_hi / b.out_of_plane_lo)[0] < (a.out_of_plane_hi / a.out_of_plane_lo)[0]


def test_profile_resolves_a_precise_rotation_rate(table):
    """A long track's rotation rate (relative error 1e-5) makes the likelihood a valley ~1e-4 decades
    wide in alpha: the profile must find its floor (three fixed refinement passes left it up to ~13 high,
    so symmetric cells were called asymmetric)."""
    pts = [(0.0, 0.2879), (0.0, 0.0517), (0.0, 0.613)]
    obs = synthetic_observables(pts, se=(0.05, 0.05, 0.05))
    obs["dT_rot_beats_se"] = 1e-5 * obs.dT_rot_beats
    res = lut.infer(obs, table, models="xyz-k2pi", lr_reference="chi2")
    # exact observables of a symmetric beat: the best fit is the truth (chi2 ~ 0) and B = 0 is not rejected
    assert (res.chi2_min < 0.05).all(), res.chi2_min.to_numpy()
    assert (res.lr_symmetric < 0.05).all(), res.lr_symmetric.to_numpy()
    assert np.allclose(res.out_of_plane, [p[1] for p in pts], rtol=0.03)


def test_reference_allows_for_estimated_standard_errors(table):
    """The simulated reference draws Student t with the bootstrap's degrees of freedom (blocks - 1)."""
    from spermtrack.lut.infer import _boundary_tail, se_dof
    from spermtrack.observables.sampling import block_layout

    # 12 s at 10 Hz and 50 fps: 119 whole beats in blocks of 3 beats -> 40 blocks, 39 degrees of freedom
    assert tuple(int(v) for v in block_layout(119)) == (3, 40)
    assert se_dof({"n_samples": 600, "fps": 50.0, "beat_frequency_hz": 10.0}) == 39.0
    assert se_dof({"n_samples": 101, "fps": 50.0, "beat_frequency_hz": 10.0}) == 19.0  # 20 beats: 1 beat a block
    assert se_dof({"fps": 50.0}) is None
    # the tail of a boundary LR: heavier with estimated errors, the normal one in the limit
    assert _boundary_tail(6.0, 19.0) > 1.2 * _boundary_tail(6.0, None)
    assert _boundary_tail(6.0, 1e6) == pytest.approx(_boundary_tail(6.0, None), rel=1e-3)
    assert _boundary_tail(0.0, 19.0) == 1.0
    # a symmetric cell 2.7 sigma off in psi1: the t reference gives the larger p
    obs = synthetic_observables([(0.0, 0.2)], se=(0.3, 0.3, 0.3), dT_rot=False)
    obs["psi1_deg"] += 2.7 * 0.3
    p_n = lut.infer(obs, table, models="xyz-k2pi", lr_se_dof=None).p_symmetric.iloc[0]
    obs = obs.assign(n_samples=101, fps=50.0, beat_frequency_hz=10.0)  # 20 beats: 19 degrees of freedom
    p_t = lut.infer(obs, table, models="xyz-k2pi").p_symmetric.iloc[0]
    assert p_n < p_t < 0.2, (p_n, p_t)
    with pytest.raises(ValueError, match="lr_se_dof"):
        lut.infer(obs, table, lr_se_dof="student")
