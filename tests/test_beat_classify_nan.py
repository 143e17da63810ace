"""classify on tracks with NaN orientation rows: path modes need positions only."""
import numpy as np
import pytest

import sim
from spermtrack import Tracks
from spermtrack.classify import classify, path_features
from spermtrack.orientation import E1_COLUMNS, E3_COLUMNS, track_axes


@pytest.fixture(scope="module")
def rolling():
    s = sim.simulate(sim.XYZWaveform(k=2 * np.pi, alpha=0.3, B=0.1), n_phases=16)
    df, meta = s.track_table(fps=500, duration_s=1.0, length_um=45, beat_hz=20)
    return df, meta


@pytest.mark.parametrize("kind", ["quaternion", "directors"])
def test_nan_orientation_rows_do_not_fail_classify(rolling, kind):
    df, meta = rolling
    clean = Tracks(df.copy(), dict(meta))
    holed = df.copy()
    if kind == "directors":
        ax = track_axes(holed)
        holed = holed.drop(columns=["qw", "qx", "qy", "qz"])
        holed[E3_COLUMNS], holed[E1_COLUMNS] = ax["e3"], ax["e1"]
        cols = E3_COLUMNS + E1_COLUMNS
    else:
        cols = ["qw", "qx", "qy", "qz"]
    holed.loc[[10, 11, 300], cols] = np.nan
    ref, got = classify(clean).iloc[0], classify(Tracks(holed, dict(meta))).iloc[0]
    assert got["mode_status"] == "ok" and got["mode"] == ref["mode"]
    fa, fb = path_features(clean).iloc[0], path_features(Tracks(holed, dict(meta))).iloc[0]
    # the head roll from the remaining rows: the exact roll per beat is -187 deg (|wrapped| = 173)
    assert np.isfinite(fb["head_roll_deg_per_beat"])
    assert abs(fb["head_roll_deg_per_beat"] - fa["head_roll_deg_per_beat"]) < 1.0
