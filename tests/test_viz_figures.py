"""Atlas figures: drawn from LUT columns, written as non-empty PNGs, failures reported per figure."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from spermtrack.viz import figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def small_lut() -> pd.DataFrame:
    """A LUT-shaped table (data_schema/lut.schema.json columns) with smooth made-up values."""
    rows = []
    for fam, model in (("xyz-k2pi", "xyz"), ("kappa", "kappa")):
        for i, b in enumerate(np.linspace(0, 0.5, 4)):
            for j, a in enumerate(np.geomspace(1e-3, 1, 6)):
                r = dict(family=fam, model=model, k=2 * np.pi, i_asym=i, i_oop=j, asymmetry=b, out_of_plane=a,
                         status="ok" if (i, j) != (3, 5) else "failed", psi1_deg=90 - 30 * b * (1 - a),
                         psi2_deg=90 - 5 * a, psi3_deg=10 + 20 * a, dT_rot_beats=np.inf if j == 0 else 1 / a,
                         progressive_speed=0.1 * (1 - b) * (1 + a), mode=["SR", "TR", "HR", "SS"][(i + j) % 4])
                for p in figures.CASA_DEVIATION_PARAMETERS:
                    r[f"casa_{p}_dev"] = -0.3 * a + 0.05 * b
                rows.append(r)
    return pd.DataFrame(rows)


def test_grid_values_and_edges():
    d = figures.family_frame(small_lut(), "xyz-k2pi")
    a, o, z = figures.grid_values(d, "psi1_deg")
    assert z.shape == (4, 6) and np.isnan(z[3, 5])  # the failed point is left out, not interpolated
    np.testing.assert_allclose(z[1, 2], 90 - 30 * a[1] * (1 - o[2]))
    e = figures._edges(o, log=True)
    np.testing.assert_allclose(np.sqrt(e[1:] * e[:-1]), o, rtol=1e-12)  # geometric cell centres
    np.testing.assert_allclose(figures._edges(np.array([0.0, 1, 2]), log=False), [-0.5, 0.5, 1.5, 2.5])


def test_psi_figure_draws_one_curve_per_asymmetry():
    fig = figures.plot_psi_vs_alpha(small_lut(), "xyz-k2pi")
    ax = fig.axes[0]
    assert len(ax.lines) == 4 + 1  # four B values + the 90 deg guide
    assert ax.get_xscale() == "log"
    y = ax.lines[0].get_ydata()
    np.testing.assert_allclose(y, 90.0)  # B = 0 curve: psi1 = 90


def test_missing_columns_are_reported_not_fatal(tmp_path):
    lut = small_lut().drop(columns=[c for c in small_lut().columns if c.startswith("casa_")])
    table = figures.save_atlas(lut, tmp_path, families_=["kappa"], dpi=40).set_index(["figure", "family"])
    assert table.loc[("casa_deviation", "kappa"), "status"].startswith("ValueError: the LUT has no CASA")
    assert table.loc[("psi_vs_alpha", "kappa"), "status"] == "ok"
    with pytest.raises(ValueError, match="no usable rows"):
        figures.family_frame(lut, "xyz-kpi")


def _make_figures_module():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "make_figures.py"
    spec = importlib.util.spec_from_file_location("make_figures", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class _FakeLUT:
    def __init__(self, data):
        self.data = data


def test_make_figures_script_writes_every_output(tmp_path, monkeypatch):
    mod = _make_figures_module()
    lut = small_lut()
    lut = lut[lut.family == "kappa"].drop(columns=[c for c in lut.columns if c.startswith("casa_") and "VCL" not in c])
    monkeypatch.setattr(mod, "get_lut", lambda args, outdir: (_FakeLUT(lut), "test table"))
    rc = mod.main([str(tmp_path), "--no-casa-rolls", "--dpi", "40"])
    report = pd.read_csv(tmp_path / "figures.csv")
    assert rc == 0, report
    assert set(report.figure) == {"psi_vs_alpha", "progressive_speed", "dT_rot", "casa_deviation", "mode_map",
                                  "example_swimmer"}
    for p in report.path:
        data = open(p, "rb").read()
        assert len(data) > 5_000
        if p.endswith(".png"):
            assert data[:8] == PNG_MAGIC
    import cv2

    cap = cv2.VideoCapture(str(tmp_path / "example_swimmer.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4 * 30 + 1


@pytest.mark.slow
def test_make_figures_from_a_fresh_small_lut(tmp_path):
    """The whole script as a user runs it (builds the small LUT: about 1.5 min on 2 busy cores)."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "make_figures.py"
    res = subprocess.run([sys.executable, str(script), str(tmp_path), "--small"], capture_output=True, text=True,
                         timeout=600)
    report = pd.read_csv(tmp_path / "figures.csv")
    ok = report[report.status == "ok"]
    assert {"psi_vs_alpha", "progressive_speed", "dT_rot", "casa_deviation"} <= set(ok.figure), res.stderr
    for p in ok.path:
        assert Path(p).stat().st_size > 5_000
