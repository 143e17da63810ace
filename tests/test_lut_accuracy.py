"""Synthetic held-out tracks: the generator, and (slow) the detection acceptance figure."""
import numpy as np
import pandas as pd
import pytest

from spermtrack import lut
from spermtrack.lut.synthetic import simulate, simulate_cells, truth_table

pytestmark = pytest.mark.skipif(not lut.default_lut_path().exists(), reason="default LUT not built yet")
obs_mod = pytest.importorskip("spermtrack.observables")


def test_simulate_cells_records_truth_and_is_reproducible():
    cells = [dict(track_id="a", model="xyz", asymmetry=0.3, out_of_plane=0.4),
             dict(track_id="b", model="kappa", asymmetry=0.0, out_of_plane=4.0)]
    sims = simulate(cells)
    one = simulate_cells(cells, duration_s=4.0, seed=5, simulations=sims)
    two = simulate_cells(cells, duration_s=4.0, seed=5, simulations=sims)
    pd.testing.assert_frame_equal(one.data, two.data)
    assert not simulate_cells(cells, duration_s=4.0, seed=6, simulations=sims).data.equals(one.data)
    assert one.meta["units"] == {"length": "um", "time": "s"} and one.meta["fps"] == 50.0
    truth = truth_table(one).set_index("track_id")
    assert truth.loc["a", "asymmetry_true"] == 0.3 and truth.loc["b", "model"] == "kappa"
    assert len(one.data) == 2 * 201
    obs = obs_mod.estimate(one).set_index("track_id")
    # the noisy-track estimate agrees with the simulator's exact psi
    assert abs(obs.loc["a", "psi1_deg"] - truth.loc["a", "exact_psi1_deg"]) < 0.5
    assert abs(obs.loc["b", "psi3_deg"] - truth.loc["b", "exact_psi3_deg"]) < 1.0


@pytest.mark.slow
def test_detection_auc_at_3deg_50fps_10s():
    """Acceptance: sigma_orient = 3 deg, 50 fps, 10 s: detection AUC >= 0.9 for B >= 0.1."""
    from sklearn.metrics import roc_auc_score

    rng = np.random.default_rng(11)
    cells = [dict(track_id=f"c{i:02d}", model="xyz", asymmetry=0.0 if i < 12 else rng.uniform(0.1, 0.5),
                  out_of_plane=10 ** rng.uniform(np.log10(0.03), 0)) for i in range(28)]
    tracks = simulate_cells(cells, fps=50.0, duration_s=10.0, noise_orient_deg=3.0, seed=4)
    res = lut.infer(obs_mod.estimate(tracks), lut.load(), models="xyz-k2pi")
    truth = truth_table(tracks).set_index("track_id").loc[res.track_id]
    asym = truth.asymmetry_true.to_numpy() > 0
    auc = roc_auc_score(asym, res.lr_symmetric.fillna(0).to_numpy())
    assert auc >= 0.9, auc
    err = np.abs(res.asymmetry.to_numpy() - truth.asymmetry_true.to_numpy())
    assert np.nanmedian(err) < 0.03
    assert (res.verdict[~asym] == "asymmetric").mean() <= 0.1
