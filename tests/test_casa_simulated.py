"""CASA on simulated swimmers against their exact screw-motion observables."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.casa import PARAMETERS, casa

sim = pytest.importorskip("sim")
pytestmark = pytest.mark.skipif(not hasattr(sim, "simulate"), reason="needs sim.simulate")

L_UM, F_HZ = 45.0, 20.0


@pytest.fixture(scope="module")
def planar():
    return sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.0, alpha=1e-3))


def _tracks(res, **kw):
    df, meta = res.track_table(fps=500.0, duration_s=1.0, length_um=L_UM, beat_hz=F_HZ, **kw)
    return Tracks(df, meta)


def test_straight_ribbon_speeds_match_the_exact_progressive_speed(planar):
    row = casa(_tracks(planar)).iloc[0]
    v = abs(planar.exact["progressive_speed"]) * L_UM * F_HZ  # L/beat -> µm/s
    assert row.casa_status == "ok" and row.window_s == pytest.approx(1 / F_HZ)
    assert row.VAP_3d == pytest.approx(v, rel=2e-3)
    # VSL: the wiggle at the two ends shifts the chord by at most the wiggle amplitude
    assert abs(row.VSL_3d - v) <= 2 * planar.exact["wiggle_amplitude"] * L_UM / 1.0
    assert row.VCL_3d > row.VAP_3d
    # ALH: twice the lateral wiggle, never more than twice the full wiggle amplitude
    assert 0.5 * row.ALH_max_3d <= planar.exact["wiggle_amplitude"] * L_UM * (1 + 1e-6)
    assert row.BCF_3d == pytest.approx(2 * F_HZ, abs=1.0 / 0.9)  # two crossings per beat


def test_initial_orientation_leaves_3d_casa_unchanged(planar):
    a = casa(_tracks(planar)).iloc[0]
    R0 = Rotation.from_rotvec([0.4, -1.1, 2.0])
    b = casa(_tracks(planar, R0=R0, x0=[10.0, -5.0, 3.0])).iloc[0]
    for p in PARAMETERS:
        assert b[f"{p}_3d"] == pytest.approx(a[f"{p}_3d"], rel=1e-6, abs=1e-9), p
