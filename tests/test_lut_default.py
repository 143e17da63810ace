"""The bundled default LUT, checked against the simulator itself, and the bundled example tracks."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from spermtrack import lut
from spermtrack.lut.point import flatten_exact, waveform

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not lut.default_lut_path().exists(), reason="default LUT not built yet")


@pytest.fixture(scope="module")
def table():
    return lut.load()


def test_default_lut_covers_the_spec_ranges(table):
    assert table.families == ["xyz-kpi", "xyz-k2pi", "xyz-k3pi", "kappa"]
    for fam in ("xyz-kpi", "xyz-k2pi", "xyz-k3pi"):
        g = table.grid(fam)
        assert (g.B[0], g.B[-1], g.alpha[0], g.alpha[-1]) == (0.0, 0.5, 1e-3, 1.0)
        assert np.allclose(np.diff(np.log(g.alpha)), np.log(g.alpha[1] / g.alpha[0]))  # log-spaced
    g = table.grid("kappa")
    assert (g.kappa0[0], g.kappa0[-1], g.tau[0], g.tau[-1]) == (0.0, 0.6, 1e-3, 20.0)
    assert table.meta["n_failed"] == 0
    assert table.meta["command"].startswith("spermtrack build-lut")
    assert lut.default_lut_path().stat().st_size < 5e6
    assert any(c.startswith("casa_VCL") for c in table.data.columns)


def test_symmetric_beats_give_psi1_psi2_90(table):
    sym = table.data[table.data.asymmetry == 0]
    assert np.allclose(sym.psi1_deg, 90, atol=1e-4) and np.allclose(sym.psi2_deg, 90, atol=1e-4)
    asym = table.data[(table.data.asymmetry >= 0.2) & (table.data.model == "xyz")]
    assert (np.abs(asym.psi1_deg - 90) > 0.3).all()  # asymmetry moves psi1 off 90 deg


@pytest.mark.parametrize("point", [
    dict(model="xyz", k=2 * np.pi, asymmetry=0.13, out_of_plane=0.21),
    dict(model="xyz", k=np.pi, asymmetry=0.33, out_of_plane=0.047),
    dict(model="xyz", k=3 * np.pi, asymmetry=0.42, out_of_plane=0.62),
    dict(model="xyz", k=2 * np.pi, asymmetry=0.0, out_of_plane=0.0083),
])
def test_exact_off_grid_observables_are_recovered(table, point):
    """Acceptance: exact simulated observables at off-grid parameters -> B within 0.02, alpha within 10 %."""
    import sim

    res = sim.simulate(waveform({**point, "length_convention": "arclength"}))
    ex = flatten_exact(res.exact)
    obs = pd.DataFrame([{"track_id": "x", "status": "ok", "orientation": "full", "beat_frequency_source": "meta",
                         **{f"psi{i}_deg": ex[f"psi{i}_deg"] for i in (1, 2, 3)},
                         **{f"psi{i}_deg_se": 0.0 for i in (1, 2, 3)},
                         "dT_rot_beats": ex["dT_rot_beats"], "dT_rot_beats_se": 0.0}])
    fam = lut.Grid("xyz", k=point["k"], B=[0, 1], alpha=[.1, 1]).family
    r = lut.infer(obs, table, models=fam, xi1_sign="known").iloc[0]
    assert abs(r.asymmetry - point["asymmetry"]) < 0.02
    assert abs(r.out_of_plane / point["out_of_plane"] - 1) < 0.10
    # noise-free input (se 0): the interval is ~3e-4 wide, narrower than the table's interpolation error at
    # some points (chi2_min ~33 at k = 3 pi, B 0.42), so containment is checked to 1e-3
    assert r.asymmetry_lo - 1e-3 <= point["asymmetry"] <= r.asymmetry_hi + 1e-3


def test_infer_asymmetry_on_the_bundled_examples():
    pytest.importorskip("spermtrack.observables")
    from spermtrack.cli import app

    r = CliRunner().invoke(app, ["infer-asymmetry", str(ROOT / "examples/example_tracks.csv"), "--format", "json",
                                 "--model", "xyz-k2pi"])
    assert r.exit_code == 0, r.output
    res = pd.DataFrame(json.loads(r.stdout))
    meta = json.loads((ROOT / "examples/example_tracks.csv.meta.json").read_text())
    truth = {tid: c for tid, c in meta["simulation"]["cells"].items() if c["model"] == "xyz"}
    res = res[res.track_id.isin(list(truth))].set_index("track_id")
    for tid, c in truth.items():
        row = res.loc[tid]
        assert row.lut_status.startswith("ok"), row.lut_status
        assert abs(row.asymmetry - c["asymmetry"]) < 0.06, (tid, row.asymmetry, c["asymmetry"])
        expected = "symmetric" if c["asymmetry"] == 0 else "asymmetric"
        assert row.verdict == expected, (tid, row.verdict, row.evidence)


def test_rigid_rotation_of_the_tracks_leaves_the_inference_unchanged(table):
    """Rotating and translating every track as a whole changes no psi, estimate or verdict."""
    pytest.importorskip("spermtrack.observables")
    from scipy.spatial.transform import Rotation

    from spermtrack import Tracks
    from spermtrack.io import read_tracks
    from spermtrack.observables import estimate
    from spermtrack.orientation import QUAT_COLUMNS, rotation_columns

    tracks = read_tracks(ROOT / "examples/example_tracks.csv")
    tracks = tracks.subset(["cell02", "cell03", "cell05"])
    g = Rotation.from_euler("zyx", [40, -25, 110], degrees=True)
    d = tracks.data.copy()
    d[["x", "y", "z"]] = g.apply(d[["x", "y", "z"]].to_numpy(copy=True)) + [12.0, -7.0, 30.0]
    q = rotation_columns(g * Rotation.from_quat(d[QUAT_COLUMNS].to_numpy(copy=True), scalar_first=True))
    d[QUAT_COLUMNS] = q.to_numpy()
    moved = Tracks(d, tracks.meta)
    a = lut.infer(estimate(tracks), table, models="xyz-k2pi")
    b = lut.infer(estimate(moved), table, models="xyz-k2pi")
    for c in ("psi1_deg", "psi2_deg", "psi3_deg", "asymmetry", "asymmetry_hi", "out_of_plane"):
        assert np.allclose(a[c], b[c], atol=1e-3), c
    assert list(a.verdict) == list(b.verdict)
