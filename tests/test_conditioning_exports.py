"""Conditioning on realistic synthetic SpermQ-MF exports of simulated swimmers (faults with known truth)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.casa import casa, casa_parameters
from spermtrack.conditioning import condition
from spermtrack.io import read_tracks, validate
from spermtrack.io.synthetic_spermq import ExportFaults, write_synthetic_spermq

from _spermq_sim import CELLS, swimmer_centreline, swimmer_export, zscan_centreline

FPS = 500.0
KINDS = {"jump_frame", "late_trace_start", "filled_gap", "trimmed_edge", "split_at_gap", "split_at_jump"}


def _frames(problems, kinds) -> set[int]:
    out: set[int] = set()
    for p in problems:
        if p.kind in kinds and p.rows:
            for part in p.rows.split(","):
                a, _, b = part.partition("-")
                out.update(range(int(a), int(b or a) + 1))
    return out


@pytest.fixture(scope="module", params=["human", "urchin"])
def faulty(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(request.param)
    (folder / "clean").mkdir()
    export, truth = swimmer_export(folder, request.param, seed=3)
    clean, _ = swimmer_export(folder / "clean", request.param, faults=ExportFaults.none(), seed=3)
    return request.param, export, clean, truth


def test_generator_writes_the_quirks_and_the_truth(faulty):
    _, export, _, _ = faulty
    raw = export.path.read_bytes()
    assert b"\xa9" in raw and raw.decode("latin-1").splitlines()[1].startswith("\t0,000\t0,550")
    counts = export.truth["fault"].value_counts()
    assert counts["nan"] == 3 and counts["jump"] == 3 and counts["late_start"] == 3 and counts["partial"] == 2
    t = read_tracks(export.path, fps=FPS)
    head = t.data.set_index(np.rint(t.data["t"] * FPS).astype(int))[["x", "y", "z"]]
    truth = export.truth.set_index("frame")
    for f in export.truth.loc[export.truth.fault == "jump", "frame"]:
        d = np.linalg.norm(head.loc[f].to_numpy() - truth.loc[f, ["x", "y", "z"]].to_numpy(float))
        assert 13.0 < d < 24.0  # 15-22 um plus noise
    for f, s0 in export.truth.loc[export.truth.fault == "late_start", ["frame", "size_um"]].to_numpy():
        # arc 0 of a late start is the point s0 down the noise-free flagellum
        k = int(round(s0 / 0.55))
        d = np.linalg.norm(head.loc[int(f)].to_numpy() - export.centreline[int(f), k])
        assert d < 3.0 and s0 >= 15.0
    assert set(np.flatnonzero(export.truth.fault == "nan")).isdisjoint(np.rint(t.data["t"] * FPS).astype(int))


def test_same_seed_same_files(tmp_path):
    truth = swimmer_centreline("human", duration_s=0.4)
    a = write_synthetic_spermq(truth.centreline, tmp_path / "a", seed=7, fps=FPS)
    b = write_synthetic_spermq(truth.centreline, tmp_path / "b", seed=7, fps=FPS)
    c = write_synthetic_spermq(truth.centreline, tmp_path / "c", seed=8, fps=FPS)
    assert a.path.read_bytes() == b.path.read_bytes() != c.path.read_bytes()


def test_generator_does_not_import_the_simulator():
    import spermtrack.io.synthetic_spermq as mod

    src = open(mod.__file__, encoding="utf-8").read()
    assert "import sim" not in src and "from sim" not in src


def test_every_fault_frame_reported_and_none_used(faulty):
    _, export, _, _ = faulty
    raw = read_tracks(export.path, fps=FPS)
    out = condition(raw)
    new = out.problems[len(raw.problems):]
    faults = set(export.truth.loc[export.truth.fault != "", "frame"])
    reported = _frames(new, KINDS)
    assert faults <= reported
    rejected = _frames(new, {"jump_frame", "late_trace_start"})
    jumps = set(export.truth.loc[export.truth.fault.isin(["jump", "late_start"]), "frame"])
    assert rejected == jumps  # all found, no false alarm on noisy frames
    frames = np.rint(out.data["t"] * FPS).astype(int).to_numpy()
    assert np.array_equal(frames, np.arange(frames[0], frames[-1] + 1))  # no frame missing any more
    pos = out.data[["x", "y", "z"]].to_numpy()
    truth = export.truth.set_index("frame").loc[frames, ["x", "y", "z"]].to_numpy(float)
    err = np.linalg.norm(pos - truth, axis=1)
    assert err.max() < 3.0  # the faulty frames (15+ um off) are not used
    rec = out.meta["conditioning"]["segments"][out.track_ids[0]]
    assert rec["frames_rejected"] == len(jumps) and rec["frames_filled"] == len(faults)


def test_vcl_of_the_conditioned_track_within_10_percent_of_noise_free(faulty):
    cell, export, _, _ = faulty
    beat = CELLS[cell]["beat_hz"]
    out = read_tracks(export.path, fps=FPS, conditioning={"smooth_hz": 2 * beat})
    true = casa_parameters(export.truth[["x", "y", "z"]].to_numpy(float), FPS, 1 / beat)["VCL"]
    noisy = read_tracks(export.path, fps=FPS).data[["x", "y", "z"]].to_numpy()
    got = casa_parameters(out.data[["x", "y", "z"]].to_numpy(), FPS, 1 / beat)["VCL"]
    assert got == pytest.approx(true, rel=0.10)
    assert casa_parameters(noisy, FPS, 1 / beat)["VCL"] > 1.3 * true  # what the noise alone does


def test_filled_orientation_agrees_with_truth(tmp_path):
    # no noise: the only error left is the interpolation over 1-2 frames at 500 Hz
    faults = ExportFaults(z_noise_head_um=0.0, z_noise_far_um=0.0, xy_noise_um=0.0)
    export, _ = swimmer_export(tmp_path, "human", faults=faults, seed=5)
    (tmp_path / "clean").mkdir()
    clean, _ = swimmer_export(tmp_path / "clean", "human", faults=ExportFaults.none(), seed=5)
    ref = read_tracks(clean.path, fps=FPS)
    out = read_tracks(export.path, fps=FPS, conditioning=True)
    f = export.fault_frames()
    fr = np.rint(out.data["t"] * FPS).astype(int).to_numpy()
    assert np.array_equal(fr, np.rint(ref.data["t"] * FPS).astype(int).to_numpy())
    e3, e3r = out.data[["e3x", "e3y", "e3z"]].to_numpy()[f], ref.data[["e3x", "e3y", "e3z"]].to_numpy()[f]
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", e3, e3r), -1, 1)))
    assert ang.max() < 1.0


def test_rigid_rotation_leaves_decisions_unchanged(faulty):
    _, export, _, _ = faulty
    raw = read_tracks(export.path, fps=FPS)
    R = Rotation.from_euler("xyz", [40, -65, 120], degrees=True)
    shift = np.array([100.0, -20.0, 7.0])
    rot = raw.copy()
    for cols in (["x", "y", "z"], ["e3x", "e3y", "e3z"], ["e1x", "e1y", "e1z"]):
        v = R.apply(np.array(rot.data[cols].to_numpy()))
        rot.data[cols] = v + (shift if cols[0] == "x" else 0.0)
    rot.centreline[["x", "y", "z"]] = R.apply(np.array(rot.centreline[["x", "y", "z"]].to_numpy())) + shift
    a, b = condition(raw).meta["conditioning"]["tracks"], condition(rot).meta["conditioning"]["tracks"]
    assert a == b and a[raw.track_ids[0]]["rejected_jump"]


def test_clean_export_and_clean_simulation_unchanged(faulty):
    _, _, clean, truth = faulty
    t = read_tracks(clean.path, fps=FPS)
    out = condition(t)
    pd.testing.assert_frame_equal(out.data, t.data)
    assert out.problems == t.problems and len(out.centreline) == len(t.centreline)
    head = Tracks(truth.head, truth.meta)
    out = condition(head)
    pd.testing.assert_frame_equal(out.data, head.data)
    assert out.problems == [] and out.meta["motility"][head.track_ids[0]] == "motile"


def test_long_gap_splits_with_provenance(tmp_path):
    export, _ = swimmer_export(tmp_path, "human", faults=ExportFaults(long_gap_frames=20), seed=1)
    out = read_tracks(export.path, fps=FPS, conditioning={"max_gap_frames": 5})
    assert out.track_ids == ["human/1", "human/2"]
    gap = export.truth.frame[export.truth.fault == "long_gap"].to_numpy()
    rec = out.meta["conditioning"]["tracks"]["human"]
    assert [s["track_id"] for s in rec["segments"]] == ["human/1", "human/2"]
    assert rec["segments"][0]["frames"] == f"0-{gap[0] - 1}" and rec["segments"][1]["frames"].startswith(f"{gap[-1] + 1}-")
    assert _frames(out.problems, {"split_at_gap"}) == set(gap)
    assert set(out.centreline["track_id"]) == {"human/1", "human/2"}
    assert out.meta["conditioning"]["segments"]["human/2"]["source_id"] == "human"
    # with a long enough max gap the same export is filled instead
    one = read_tracks(export.path, fps=FPS, conditioning={"max_gap_frames": 25})
    assert one.track_ids == ["human"]


def test_validate_lists_the_conditioning_problems(faulty):
    _, export, _, _ = faulty
    kinds = {p.kind for p in validate(export.path, fps=FPS, conditioning=True)}
    assert {"jump_frame", "late_trace_start", "filled_gap"} <= kinds
    assert not {"jump_frame", "filled_gap"} & {p.kind for p in validate(export.path, fps=FPS)}


def test_immotile_zscan_not_graded_and_swimmer_graded(tmp_path):
    z = write_synthetic_spermq(zscan_centreline(), tmp_path / "zscan", seed=2, fps=FPS)
    out = read_tracks(z.path, fps=FPS, conditioning=True)
    assert out.meta["motility"] == {"zscan": "immotile"}
    tab = casa(out).set_index("track_id")
    assert tab.loc["zscan", "grade_3d"] is None and tab.loc["zscan", "grade_2d"] is None
    assert "immotile: not graded" in tab.loc["zscan", "casa_status"]
    assert tab.loc["zscan", "VCL_3d"] > 0  # the numbers are still there
    export, _ = swimmer_export(tmp_path, "human", seed=2)
    tab = casa(read_tracks(export.path, fps=FPS, conditioning=True))
    assert tab.loc[0, "motility"] == "motile" and tab.loc[0, "grade_3d"] is not None
    assert tab.loc[0, "casa_frames_filled"] == 11 and tab.loc[0, "casa_frames_rejected"] == 6
    assert tab.loc[0, "casa_frames_used"] == len(export.truth)


def test_real_sample_imports_and_conditions():
    from pathlib import Path

    path = Path("/work/shared/data/spermq-mf-sample/sample_coordX.txt")
    if not path.exists():
        pytest.skip("real SpermQ-MF sample not available")
    raw = read_tracks(path, fps=FPS)
    out = condition(raw)
    rec = out.meta["conditioning"]["segments"]["sample"]
    assert out.track_ids == ["sample"] and rec["frames_used"] == 250
    assert out.meta["motility"]["sample"] == "motile"


def test_decimal_points_utf8_and_clean_export_read_back_exactly(tmp_path):
    truth = swimmer_centreline("urchin", duration_s=0.3)
    faults = ExportFaults.none(decimal=".", encoding="utf-8")
    export = write_synthetic_spermq(truth.centreline, tmp_path / "u", faults=faults, seed=0, fps=FPS)
    text = export.path.read_text(encoding="utf-8")
    assert "\t0.550\t" in text.splitlines()[1] and "," not in text.splitlines()[2]
    t = read_tracks(export.path, fps=FPS)
    np.testing.assert_allclose(t.data[["x", "y", "z"]], export.truth[["x", "y", "z"]], atol=1e-6)
    with pytest.raises(ValueError, match="too short"):
        write_synthetic_spermq(truth.centreline, tmp_path / "v", faults=ExportFaults(nan_frames=40), fps=FPS)
    with pytest.raises(ValueError, match="one with track_id"):
        two = pd.concat([truth.centreline, truth.centreline.assign(track_id="other")])
        write_synthetic_spermq(two, tmp_path / "w", fps=FPS)
