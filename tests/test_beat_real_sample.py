"""The real SpermQ-MF sample (not shipped: read from the shared data folder when it is there)."""
from pathlib import Path

import numpy as np
import pytest

_REL = Path("shared") / "data" / "spermq-mf-sample" / "sample_coordX.txt"
SAMPLE = next((p / _REL for p in Path(__file__).resolve().parents if (p / _REL).exists()), _REL)
pytestmark = pytest.mark.skipif(not SAMPLE.exists(), reason="the real SpermQ-MF sample is not available here")


def test_real_sample_beat_roll_and_spermq_mf_lines():
    from spermtrack.beat import beat_analysis
    from spermtrack.io import read_tracks
    from spermtrack.viz import centreline_arrays

    tracks = read_tracks(SAMPLE, fps=500.0)
    row = beat_analysis(tracks).iloc[0]
    assert row.beat_status == "ok" and 18.5 < row.beat_frequency_hz < 20.5
    assert 9.0 < row.roll_hz < 10.5
    f, r = row.beat_frequency_hz, abs(row.roll_hz)
    # SpermQ-MF's own lab-frame head-angle spectrum: lines at 10 and 28 Hz (2 Hz bins) = f -+ f_roll
    assert abs((f - r) - 10.0) < 1.5 and abs((f + r) - 28.0) < 2.5
    assert abs(row.lab_peak_hz - (f - r)) < 1.0
    assert abs(tracks.meta["beat_frequency_hz"] - f) < 1e-9          # analyze gets the body-frame beat
    arrays = centreline_arrays(tracks)
    assert arrays["sample"].shape[0] == len(tracks.data) and np.isfinite(arrays["sample"]).all()


def test_real_sample_observables_see_the_roll():
    from spermtrack.io import read_tracks
    from spermtrack.observables import estimate

    tracks = read_tracks(SAMPLE, fps=500.0)
    est = estimate(tracks, n_boot=0).iloc[0]
    assert est.status == "ok"
    assert 1.8 < est.dT_rot_beats < 2.2              # about half a turn per beat
