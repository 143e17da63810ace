"""Batch inputs (files, directories, globs, SpermQ-MF sets), per-beat windows, status codes, non-finite values."""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from _cli_helpers import example_copy, invoke
from _io_helpers import spermq_truth, write_spermq
from spermtrack.cli._inputs import resolve_inputs
from spermtrack.io import read_tracks
from spermtrack.status import CODES, add_status_codes, status_code
from spermtrack.windows import split_windows


def test_resolve_files_directories_globs_and_spermq_sets(tmp_path):
    a = example_copy(tmp_path, "a.csv", n_tracks=1, seconds=1)
    b = example_copy(tmp_path, "b.csv", n_tracks=1, seconds=1)
    (tmp_path / "notes.txt").write_text("not a track file")
    frames, arc, lab, _, _ = spermq_truth(n_frames=40)
    write_spermq(tmp_path, "cell", frames, arc, lab)
    found = resolve_inputs([tmp_path])
    names = sorted(p.name for p in found)
    assert names == ["a.csv", "b.csv", "cell_coordX.txt"]  # sidecars, notes and the Y/Z files are parts
    # the same file named three ways, and a set by its Z file, each once
    again = resolve_inputs([a, tmp_path / "a.csv", tmp_path / "*.csv", tmp_path / "cell_coordZ.txt",
                            tmp_path / "cell_coordY.txt"])
    assert [p.name for p in again] == ["a.csv", "b.csv", "cell_coordX.txt"]
    assert b in again


def test_batch_one_table_with_source_and_a_bad_file(tmp_path):
    a = example_copy(tmp_path, "a.csv", n_tracks=2, seconds=2)
    b = example_copy(tmp_path, "b.csv", n_tracks=1, seconds=2, ids=["other"])
    bad = tmp_path / "c.csv"
    bad.write_bytes(b"\x00\x01 not a table\n\xff\xfe")
    out = tmp_path / "out" / "casa.json"
    out.parent.mkdir()
    res = invoke("casa", tmp_path / "*.csv", "-o", out)
    assert res.exit_code == 1, res.output  # the unreadable file is reported, the others analysed
    assert "c.csv" in res.stderr and "file skipped" in res.stderr
    rows = json.loads(out.read_text())
    assert [(r["source"], r["track_id"]) for r in rows] == [(str(a), "cell01"), (str(a), "cell02"), (str(b), "other")]
    res = invoke("casa", a, b)  # terminal: the source column is shown for several files
    assert res.exit_code == 0 and "b.csv" in res.stdout


def test_batch_with_only_unreadable_files_exits_2(tmp_path):
    for n in "xy":
        (tmp_path / f"{n}.csv").write_text("")
    res = invoke("classify", tmp_path / "x.csv", tmp_path / "y.csv")
    assert res.exit_code == 2


def test_split_windows_cut_at_whole_beats():
    tracks = read_tracks(example_copy_path())
    f = tracks.meta["beat_frequency_hz"]
    windows, table = split_windows(tracks, n_beats=25)
    per = table[table["track_id"] == "cell01"]
    # 10 s at 10 Hz = 100 beats = 4 windows of 25 beats, 2.5 s apart, every sample in exactly one window
    assert list(per["window"]) == [0, 1, 2, 3]
    np.testing.assert_allclose(np.diff(per["t_start"]), 25 / f)
    np.testing.assert_allclose(per["t_end"] - per["t_start"], 25 / f)
    assert per["window_complete"].all() and per["window_n_samples"].sum() == len(tracks.track("cell01"))
    assert len(windows.data) == len(tracks.data)
    # a window of 7 beats leaves a partial last window, said so
    _, t7 = split_windows(tracks.subset(["cell01"]), n_beats=7)
    assert len(t7) == math.ceil(100 / 7) and not t7["window_complete"].iloc[-1]
    assert t7["window_beats"].iloc[-1] == pytest.approx(100 - 14 * 7, abs=0.11)


def example_copy_path():
    from _cli_helpers import EXAMPLE

    return EXAMPLE


def test_analyze_window_beats_rows_and_values(tmp_path):
    path = example_copy(tmp_path, n_tracks=2, seconds=5)
    res = invoke("analyze", path, "--window-beats", "25", "--n-boot", "0", "-j", "1", "--format", "csv")
    assert res.exit_code == 0, res.output
    from io import StringIO

    df = pd.read_csv(StringIO(res.stdout))
    assert list(zip(df["track_id"], df["window"])) == [("cell01", 0), ("cell01", 1), ("cell02", 0), ("cell02", 1)]
    assert list(df["t_start"]) == [0, 2.5, 0, 2.5] and (df["status_code"] == "ok").all()
    whole = invoke("analyze", path, "--n-boot", "0", "-j", "1", "--format", "csv")
    w = pd.read_csv(StringIO(whole.stdout)).set_index("track_id")
    # psi is a property of the cell: each window agrees with the whole track within a few degrees
    for _, r in df.iterrows():
        assert abs(r["psi3_deg"] - w.at[r["track_id"], "psi3_deg"]) < 3


def test_per_beat_too_short_for_psi_says_so(tmp_path):
    path = example_copy(tmp_path, n_tracks=1, seconds=1)
    res = invoke("analyze", path, "--per-beat", "--n-boot", "0", "-j", "1", "--format", "json")
    assert res.exit_code == 1, res.output  # every window has a status: psi needs two whole beats
    rows = json.loads(res.stdout)
    assert len(rows) == 10 and all(r["status_code"] == "too_short" for r in rows)
    assert all(r["VCL_3d"] is not None and r["VCL_3d"] > 0 for r in rows)  # speeds per beat are there


@pytest.mark.parametrize("text, code", [
    ("ok", "ok"), ("ok; 3 rows with missing t/x/y/z left out", "ok"),
    ("too short: 12 samples (need 16)", "too_short"),
    ("no beat frequency: no clear spectral peak", "no_beat_frequency"),
    ("missing or invalid orientation at samples 3-5; too short: 2 whole beats (need 2)", "missing_orientation"),
    ("3D: track (5 samples) is not longer than the averaging window (5 frames): VAP", "too_short"),
    ("weak evidence: best mode SR with probability 0.41 < 0.6", "weak_evidence"),
    ("cannot decide: psi too uncertain", "undecided"), ("off the table: no kappa beat fits", "off_table"),
    ("not computed: no sampling rate", "not_computed"), ("something new", "other"), (float("nan"), "other"),
])
def test_status_codes(text, code):
    assert status_code(text) == code and code in CODES


def test_status_code_columns_follow_status_columns():
    df = pd.DataFrame({"track_id": ["a", "b"], "status": ["ok", "too short: 3 samples"], "casa_status": ["ok", "x"]})
    out = add_status_codes(df)
    assert list(out.columns) == ["track_id", "status", "casa_status", "status_code", "casa_status_code"]
    assert list(out["status_code"]) == ["ok", "too_short"] and list(out["casa_status_code"]) == ["ok", "other"]


def test_non_finite_convention(tmp_path):
    from spermtrack.cli._output import records, write_table

    df = pd.DataFrame({"i": [0, 1, 2, 3], "a": [1.0, np.nan, np.inf, -np.inf]})
    df.attrs["units"] = {"a": "s"}
    assert [r["a"] for r in records(df)] == [1.0, None, None, None]
    write_table(df, tmp_path / "x.csv")
    assert (tmp_path / "x.csv").read_text().splitlines() == ["i,a", "0,1.0", "1,", "2,inf", "3,-inf"]
    write_table(df, tmp_path / "x.json")
    assert [r["a"] for r in json.loads((tmp_path / "x.json").read_text())] == [1.0, None, None, None]
    assert json.loads((tmp_path / "x.json.meta.json").read_text())["units"] == {"a": "s"}


def _inference(weights):
    rows = []
    for tid, w in weights.items():
        for i, (model, wt) in enumerate(w.items()):
            rows.append({"track_id": tid, "model": model, "best_model": i == 0, "family_weight": wt,
                         "lut_status": "ok", "verdict": "asymmetric", "asymmetry_param": "B", "asymmetry": 0.1 * i,
                         "asymmetry_lo": 0.0, "asymmetry_hi": 0.2, "out_of_plane_param": "alpha",
                         "out_of_plane": 0.5, "out_of_plane_lo": 0.4, "out_of_plane_hi": 0.6, "p_symmetric": 0.01})
    return pd.DataFrame(rows)


def test_infer_best_rows_by_family_weight():
    from spermtrack.cli.infer import best_rows, terminal_view

    res = _inference({"a": {"xyz-kpi": 0.1, "kappa": 0.7, "xyz-k2pi": 0.2},
                      "b": {"xyz-kpi": float("nan"), "kappa": float("nan")}})  # b: no family fitted
    best = best_rows(res)
    assert list(best["track_id"]) == ["a", "b"]  # one row per track, none dropped
    assert best["model"].tolist() == ["kappa", "xyz-kpi"]  # the weight decides, not best_model
    view = terminal_view(best.assign(lut_status_code="ok"), res, batch=False)
    assert view.loc[0, "weights"] == "kappa 0.70, xyz-k2pi 0.20, xyz-kpi 0.10"
    assert view.loc[0, "asymmetry"] == "B=0.1 [0, 0.2]"
    # without weights the inference's own best_model flag decides
    assert best_rows(res.drop(columns="family_weight"))["model"].tolist() == ["xyz-kpi", "xyz-kpi"]


def test_infer_all_families(tmp_path):
    path = example_copy(tmp_path, n_tracks=2, seconds=4)
    one = json.loads(invoke("infer-asymmetry", path, "--n-boot", "5", "--format", "json").stdout)
    every = json.loads(invoke("infer-asymmetry", path, "--n-boot", "5", "--all-families", "--format", "json").stdout)
    assert [r["track_id"] for r in one] == ["cell01", "cell02"]
    assert len(every) == 2 * len({r["model"] for r in every}) and len(every) > len(one)
    best = {(r["track_id"], r["model"]) for r in every if r["best_model"]}
    assert {(r["track_id"], r["model"]) for r in one} == best  # (no family weights yet: the best fit)


def test_beat_command_on_a_synthetic_export_with_the_shared_options(tmp_path):
    frames, arc, lab, _, _ = spermq_truth(n_frames=400, beat_hz=25.0)
    x = write_spermq(tmp_path, "cell", frames, arc, lab)
    out = tmp_path / "beat.csv"
    res = invoke("beat", tmp_path, "--fps", "500", "--beat-band", "5,60", "--species", "human", "-o", out)
    assert res.exit_code in (0, 1), res.output
    df = pd.read_csv(out)
    assert len(df) == 1 and df["source"].iloc[0] == str(x)  # the set, once, by its X file
    assert df["beat_frequency_hz"].iloc[0] == pytest.approx(25.0, rel=0.02)
    assert "beat_status_code" in df.columns
    assert invoke("beat", x, "--fps", "500", "--beat-band", "60,5").exit_code == 2


def test_an_unexpected_error_in_one_file_of_a_batch_skips_only_that_file(tmp_path, monkeypatch):
    import spermtrack.casa

    real = spermtrack.casa.casa

    def flaky(tracks, **kw):
        if "other" in tracks.track_ids:
            raise RuntimeError("boom")
        return real(tracks, **kw)

    monkeypatch.setattr(spermtrack.casa, "casa", flaky)
    a = example_copy(tmp_path, "a.csv", n_tracks=2, seconds=2)
    b = example_copy(tmp_path, "b.csv", n_tracks=1, seconds=2, ids=["other"])
    res = invoke("casa", a, b, "--format", "json")
    assert res.exit_code == 1, res.output
    assert [r["track_id"] for r in json.loads(res.stdout)] == ["cell01", "cell02"]
    assert f"error: {b}: RuntimeError: boom (file skipped)" in res.stderr


def test_terminal_names_the_files_of_a_batch_briefly():
    from spermtrack.cli._output import display_sources

    assert display_sources(["/lab/day1/a.csv", "/lab/day1/b.csv", "/lab/day1/a.csv"]) == ["a.csv", "b.csv", "a.csv"]
    # the same file name in two folders: the paths below their common folder
    assert display_sources(["/lab/day1/a.csv", "/lab/day2/a.csv"]) == ["day1/a.csv", "day2/a.csv"]


def test_analyze_progress_names_the_stages_the_workers_run(tmp_path, monkeypatch):
    """With workers the first (and only) progress label names all three parts they compute; in one
    process the parts are named one after the other."""
    from spermtrack import parallel
    from spermtrack.cli import _progress

    labels: list[str] = []
    monkeypatch.setattr(_progress.StageProgress, "stage", lambda self, name: labels.append(name))
    monkeypatch.setattr(parallel, "MIN_PARALLEL_ROWS", 0)
    # the partitions computed here, one after the other (what is tested is the label, not the pool)
    monkeypatch.setattr(parallel, "map_tasks", lambda fn, tasks, **kw: [fn(t) for t in tasks])
    path = example_copy(tmp_path, n_tracks=3, seconds=2)
    for jobs in ("2", "1"):
        labels.clear()
        r = invoke("analyze", path, "--n-boot", "5", "--jobs", jobs, "-o", tmp_path / f"a{jobs}.csv")
        assert r.exit_code in (0, 1), r.stderr
        want = (["observables, CASA and path modes (workers)"] if jobs == "2"
                else ["observables", "CASA", "path modes"])
        assert labels == want
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "a2.csv"), pd.read_csv(tmp_path / "a1.csv"))
