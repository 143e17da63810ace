"""Head presets as simulation and LUT parameters; a LUT for another head is flagged."""
import warnings

import numpy as np
import pytest

import sim
from spermtrack import lut
from spermtrack.lut.compat import (HeadMismatchWarning, check_tracks, head_mismatch, lut_discretisation,
                                   lut_head)


def test_presets_in_flagellum_lengths_and_recorded():
    h = sim.Head.preset("human")
    assert h == sim.Head(species="human")  # the default head is the human preset
    np.testing.assert_allclose(h.semi_axes * 45, [1.6, 1.0, 2.0])
    u = sim.Head.preset("Sea urchin")
    np.testing.assert_allclose(u.semi_axes * 42, [0.5, 0.5, 2.0])
    assert u.species == "sea_urchin" and u.length_ratio == pytest.approx(4.0 / 42)
    assert sim.Head.from_um(1.6, 1.0, 2.0, 45.0) == sim.Head()
    with pytest.raises(ValueError, match="presets: human, sea_urchin"):
        sim.Head.preset("mouse")
    res = sim.simulate(sim.XYZWaveform(B=0.2, alpha=0.5), head=u, n_phases=8,
                       disc=sim.Discretisation(head_force_n=2, head_quad_n=6, flag_force=30, flag_quad=80))
    meta = res.metadata()
    assert meta["head"]["species"] == "sea_urchin"
    assert meta["head"]["a3"] == pytest.approx(2.0 / 42)


def test_a_head_point_on_the_junction_is_refused():
    # odd head_force_n puts a head force point on the xi3 axis, where flag_points="ends" puts the
    # flagellum's first point: two equal rows, a singular system
    with pytest.raises(ValueError, match="even head_force_n"):
        sim.MobilitySolver(sim.XYZWaveform(), disc=sim.Discretisation(head_force_n=3, head_quad_n=8))
    sim.MobilitySolver(sim.XYZWaveform(), disc=sim.Discretisation.legacy(head_force_n=3, head_quad_n=8))


def test_sea_urchin_head_changes_psi_speed_and_roll_as_measured():
    # docs/simulator.md: the slender sea-urchin head (0.5, 0.5, 2.0 um on 42 um) against the
    # human one (1.6, 1.0, 2.0 um on 45 um), xyz-model k = 2 pi, B = 0.2, alpha = 0.5: psi3 up by
    # 0.16 deg, speed down by 3 %, roll per beat up by 7.5 % (less rotational drag on the head)
    wf = sim.XYZWaveform(B=0.2, alpha=0.5)
    h = sim.simulate(wf, head=sim.Head.preset("human")).exact
    u = sim.simulate(wf, head=sim.Head.preset("sea_urchin")).exact
    assert 0.08 < u["psi3_deg"] - h["psi3_deg"] < 0.3
    assert -0.06 < u["progressive_speed"] / h["progressive_speed"] - 1 < -0.01
    assert 0.04 < abs(u["roll_per_beat_deg"]) / abs(h["roll_per_beat_deg"]) - 1 < 0.12
    assert abs(u["psi1_deg"] - h["psi1_deg"]) < 0.05  # the asymmetry signature barely moves


def test_lut_metadata_round_trips_the_head_and_layout(tmp_path):
    u = sim.Head.preset("sea_urchin")
    settings = {"discretisation": {"head_force_n": 2, "head_quad_n": 4, "flag_force": 12, "flag_quad": 30},
                "n_phases": 8, "casa": False,
                "head": {"a1": u.a1, "a2": u.a2, "a3": u.a3, "species": u.species}}
    grid = lut.Grid("xyz", k=2 * np.pi, B=[0.0, 0.2], alpha=[0.3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sim.CoarseQuadratureWarning)
        lut.build(grid, output=tmp_path / "u.parquet", workers=1, progress=False, settings=settings)
    t = lut.load(tmp_path / "u.parquet")
    assert t.meta["head"]["species"] == "sea_urchin"
    assert t.meta["head"]["a1"] == pytest.approx(0.5 / 42)
    assert lut_head(t.meta) == {"species": "sea_urchin", "ratios": pytest.approx((0.5 / 42, 0.5 / 42, 2 / 42))}
    d = lut_discretisation(t.meta)
    assert (d["flag_points"], d["weights"], d["assignment"]) == ("ends", "none", "per-part")
    # a track sidecar from a human cell is flagged against this table, a sea-urchin one is not
    assert head_mismatch({"species": "human"}, t.meta)
    assert head_mismatch({"species": "sea urchin"}, t.meta) == []


def test_tables_without_layout_fields_are_legacy_and_human():
    old = {"head": {"a1": 1.6 / 45, "a2": 1.0 / 45, "a3": 2.0 / 45, "orientation": None},
           "discretisation": {"eps": 0.25 / 45, "head_force_n": 4, "head_quad_n": 10, "flag_force": 40,
                              "flag_quad": 100}}
    assert lut_discretisation(old)["flag_points"] == "centres"
    assert lut_discretisation(old)["weights"] == "area"
    assert lut_head(old)["species"] == "human"
    assert head_mismatch({"species": "human"}, old) == []
    assert head_mismatch({}, old) == [] and head_mismatch({"species": "synthetic"}, old) == []
    msgs = head_mismatch({"species": "sea_urchin"}, old)
    assert len(msgs) == 1 and "sea_urchin" in msgs[0] and "--head-preset" in msgs[0]
    # dimensions alone: a simulated track's sidecar (flagellum lengths) or semi-axes in um
    assert head_mismatch({"simulation": {"head": sim.Head.preset("sea_urchin").params()}}, old)
    dims = head_mismatch({"head": {"semi_axes_um": [1.6, 1.0, 2.6], "flagellum_length_um": 45}}, old)
    assert len(dims) == 1 and "a3" in dims[0]
    assert head_mismatch({"head": {"semi_axes_um": [1.62, 1.0, 2.0], "flagellum_length_um": 45}}, old) == []
    with pytest.warns(HeadMismatchWarning):
        check_tracks({"species": "sea_urchin"}, old)


def test_infer_asymmetry_cli_warns_on_another_species(tmp_path):
    pytest.importorskip("spermtrack.observables")
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from spermtrack.cli import app

    if not lut.default_lut_path().exists():
        pytest.skip("default LUT not built")
    root = Path(__file__).resolve().parents[1]
    src = root / "examples/example_tracks.csv"
    meta = json.loads(Path(str(src) + ".meta.json").read_text())
    meta["species"] = "sea_urchin"
    import pandas as pd

    df = pd.read_csv(src)
    df = df[df.track_id == df.track_id.iloc[0]]
    df.to_csv(tmp_path / "t.csv", index=False)
    (tmp_path / "t.csv.meta.json").write_text(json.dumps(meta))
    r = CliRunner().invoke(app, ["infer-asymmetry", str(tmp_path / "t.csv"), "--n-boot", "5", "--model", "xyz-k2pi",
                                 "--format", "json"])
    assert "species 'sea_urchin'" in r.output and "human head" in r.output
