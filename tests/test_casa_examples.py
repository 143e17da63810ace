"""The deviation-map example runs end to end on a tiny grid (slow: it simulates swimmers)."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

sim = pytest.importorskip("sim")

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "casa_deviation_maps.py"


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(sim, "simulate"), reason="needs sim.simulate")
def test_deviation_maps_tiny_grid(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("casa_deviation_maps", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "dev"
    assert mod.main(["--n-B", "2", "--n-alpha", "2", "--rolls", "2", "--duration-s", "0.5", "--out", str(out)]) == 0
    assert (tmp_path / "dev_mean.png").stat().st_size > 10_000 and (tmp_path / "dev_worst.png").exists()
    import pandas as pd

    res = pd.read_csv(tmp_path / "dev.csv")
    assert len(res) == 2 * 2 * 2 and (res.casa_status == "ok").all()
    # a nearly planar symmetric beat seen face-on (wiggle plane in focus): 2D = 3D within 1 %
    face = res[(res.B == 0) & (res.alpha == 1e-3) & (res.roll_deg == 0)].iloc[0]
    for p in ["VCL", "VSL", "VAP", "ALH_max", "BCF"]:
        assert abs(face[f"{p}_dev"]) < 0.01, p
    # ... and edge-on (roll 90 degrees) the wiggle all but disappears
    edge = res[(res.B == 0) & (res.alpha == 1e-3) & (res.roll_deg == 90)].iloc[0]
    assert edge.ALH_max_dev < -0.8 and edge.VCL_dev < -0.5
    assert np.isfinite(res.VCL_3d).all()
    assert "ALH_mean" in capsys.readouterr().out
