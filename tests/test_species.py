"""Species presets: WHO/human criteria, sea urchin without borrowed criteria, unknown sidecar species."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from spermtrack import Tracks
from spermtrack.casa import CasaThresholds, casa
from spermtrack.species import SPECIES, beat_band_hz, custom_species, get_species

FPS = 60.0


def _hyper_cell(meta: dict | None = None) -> Tracks:
    """A vigorous, non-linear human-like path at 60 Hz: VCL > 150 um/s, LIN < 0.5, ALH > 7 um."""
    t = np.arange(120) / FPS
    x = 20 * t + 6 * np.cos(2 * np.pi * 8 * t)
    y = 8 * np.sin(2 * np.pi * 8 * t)
    df = pd.DataFrame({"track_id": "c", "t": t, "x": x, "y": y, "z": 0.5 * np.sin(2 * np.pi * 3 * t)})
    return Tracks(df, {"fps": FPS, **(meta or {})})


def test_presets_and_lookup():
    human = get_species("human")
    assert human.grades == CasaThresholds() and human.hyperactivation
    assert human.grades.rapid_um_s == 25.0 and human.grades.slow_um_s == 5.0   # WHO 2021
    assert get_species("Sea urchin") is SPECIES["sea_urchin"] is get_species({"species": "Arbacia punctulata"})
    assert get_species("sea-urchin") is SPECIES["sea_urchin"]
    assert get_species(None) is human and get_species({"species": "synthetic"}) is human
    assert beat_band_hz("sea_urchin") == (20.0, 90.0) and beat_band_hz() == (5.0, 40.0)
    lo, hi = beat_band_hz("human")
    assert lo < human.beat_frequency_hz < hi
    with pytest.raises(ValueError, match="unknown species 'bull'"):
        get_species("bull")
    with pytest.raises(ValueError, match="custom_species"):
        get_species("custom")
    bull = get_species({"species": "bull"})
    assert bull.grades is None and "no preset" in bull.status
    with pytest.raises(ValueError, match="beat_band_hz"):
        custom_species(beat_band_hz=(30.0, 10.0))


def test_human_grades_and_hyperactivation():
    tab = casa(_hyper_cell())
    assert tab.loc[0, "grade_3d"] in ("rapid", "slow") and bool(tab.loc[0, "hyperactivated_3d"])
    assert tab.loc[0, "species"] == "human" and tab.attrs["species"]["name"] == "human"


@pytest.mark.parametrize("how", ["argument", "sidecar"])
def test_sea_urchin_never_gets_human_thresholds(how):
    tr = _hyper_cell({"species": "sea urchin"} if how == "sidecar" else None)
    tab = casa(tr, species="sea_urchin" if how == "argument" else None)
    human = casa(_hyper_cell())
    assert tab.loc[0, "grade_3d"] is None and pd.isna(tab.loc[0, "hyperactivated_3d"])
    assert "sea urchin" in tab.loc[0, "casa_status"]
    assert tab.loc[0, "VCL_3d"] == human.loc[0, "VCL_3d"]   # the values are the same, only classes differ


def test_unknown_sidecar_species_not_graded_custom_is():
    tab = casa(_hyper_cell({"species": "bull"}))
    assert tab.loc[0, "grade_3d"] is None and "'bull' has no preset" in tab.loc[0, "casa_status"]
    bull = custom_species(grades={"rapid_um_s": 80.0, "hyper_vcl_um_s": 1000.0}, beat_band_hz=(5, 30), name="bull")
    tab = casa(_hyper_cell({"species": "bull"}), species=bull)
    assert tab.loc[0, "species"] == "bull" and tab.loc[0, "grade_3d"] in ("rapid", "slow")
    assert not bool(tab.loc[0, "hyperactivated_3d"])           # its own VCL criterion, not 150 um/s
    grades_only = custom_species(grades={"rapid_um_s": 80.0}, hyperactivation=False, beat_band_hz=(5, 30))
    tab = casa(_hyper_cell(), species=grades_only)
    assert tab.loc[0, "grade_3d"] is not None and pd.isna(tab.loc[0, "hyperactivated_3d"])
    assert "no hyperactivation criterion" in tab.loc[0, "casa_status"]
