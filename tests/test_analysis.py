"""spermtrack.analysis.analyze: observables + CASA (+ mode) joined per track."""
from pathlib import Path

import numpy as np
import pytest

from spermtrack import Tracks
from spermtrack.analysis import analyze
from spermtrack.io import read_tracks


@pytest.fixture(scope="module")
def example():
    return read_tracks(Path(__file__).resolve().parents[1] / "examples" / "example_tracks.csv")


def test_analyze_joins_every_part_one_row_per_track(example):
    sub = example.subset(example.track_ids[:2])
    table = analyze(sub, n_boot=20)
    assert list(table["track_id"]) == sub.track_ids
    for col in ["status", "psi1_deg", "mode", "mode_confidence", "mode_status", "p_HR", "casa_status", "VCL_3d", "VCL_2d", "VCL_dev", "casa_window_s"]:
        assert col in table.columns
    assert (table["status"] == "ok").all() and (table["casa_status"] == "ok").all()
    assert set(table["mode"]) <= {"SR", "CR", "HR", "TR", "SS", "HL", "unclassified"}
    # over many revolutions the straight-line speed is the progressive speed along the axis (um/s)
    assert np.allclose(table["VSL_3d"], table["progressive_speed"], rtol=0.02)


def test_analyze_reports_missing_sampling_rate_per_track_instead_of_failing(example):
    sub = example.subset(example.track_ids[:1])
    df = sub.data.copy()
    df["t"] = df["t"] * (1 + 1e-3 * np.random.default_rng(0).random(len(df))).cumprod()  # irregular timestamps
    meta = {k: v for k, v in sub.meta.items() if k != "fps"}
    table = analyze(Tracks(df, meta), n_boot=0)
    assert len(table) == 1
    assert table["casa_status"].iloc[0] != "ok"
