"""Batch inputs of the commands that write files: convert -o DIR, view (one recording), beat --kymographs/--movie."""
from __future__ import annotations

import io
import json

import pandas as pd
import pytest

from _cli_helpers import example_copy, invoke
from _spermq_sim import swimmer_export
from spermtrack.io import read_tracks
from spermtrack.io.synthetic_spermq import ExportFaults


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Two short SpermQ-MF exports of the same simulated cell, in two folders (same stem "human")."""
    root = tmp_path_factory.mktemp("batch_out")
    paths = []
    for name in ("a", "b"):
        (root / name).mkdir()
        swimmer_export(root / name, "human", faults=ExportFaults(), duration_s=0.4)
        paths.append(root / name / "human_coordX.txt")
    return root, paths


def test_convert_a_folder_one_table_per_input_and_a_bad_file(tmp_path):
    a = example_copy(tmp_path, "a.csv", n_tracks=2, seconds=1)
    b = example_copy(tmp_path, "b.csv", n_tracks=1, seconds=1, ids=["other"])
    (tmp_path / "c.csv").write_bytes(b"\x00\x01 not a table\n\xff\xfe")
    out = tmp_path / "out"
    out.mkdir()
    res = invoke("convert", tmp_path / "*.csv", "-o", out, "--to", "parquet")
    assert res.exit_code == 1, res.output  # the unreadable file is reported by name, the others written
    assert "c.csv" in res.stderr and "file skipped" in res.stderr and "1 of 3 inputs not converted" in res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["a.parquet", "a.parquet.meta.json", "b.parquet",
                                                    "b.parquet.meta.json"]
    for src, name in ((a, "a"), (b, "b")):
        back, orig = read_tracks(out / f"{name}.parquet"), read_tracks(src)
        assert back.track_ids == orig.track_ids and len(back.data) == len(orig.data)
        assert back.meta["fps"] == orig.meta["fps"]
    # several inputs into one table file: refused before anything is written
    res = invoke("convert", a, b, "-o", tmp_path / "all.csv")
    assert res.exit_code == 2 and "existing directory" in res.stderr and not (tmp_path / "all.csv").exists()


def test_convert_same_stems_in_two_folders_keep_apart(exports, tmp_path):
    root, paths = exports
    res = invoke("convert", *paths, "--fps", "500", "-o", tmp_path)
    assert res.exit_code in (0, 1), res.output
    names = sorted(p.name for p in tmp_path.glob("*.csv"))
    assert names == ["a_human.csv", "b_human.csv"]  # the stems are alike: led by their folder
    assert (tmp_path / "a_human.csv.centreline.parquet").exists()


def test_view_several_inputs_one_recording_per_source_paths(tmp_path):
    from spermtrack.viz import rrd_summary

    a = example_copy(tmp_path, "a.csv", n_tracks=1, seconds=1)
    b = example_copy(tmp_path, "b.csv", n_tracks=1, seconds=1)  # the same track id in both files
    rrd, report = tmp_path / "v.rrd", tmp_path / "r.json"
    res = invoke("view", a, b, "--rrd", rrd, "-o", report, "--no-observables", "--no-casa", "--no-modes")
    assert res.exit_code == 0, res.output
    rows = json.loads(report.read_text())
    assert [(r["source"], r["track_id"]) for r in rows] == [(str(a), "cell01"), (str(b), "cell01")]
    entities = set(rrd_summary(rrd)["entity"])
    assert {"/world/a/cell01/path", "/world/b/cell01/path", "/world/a/cell01/head"} <= entities
    assert not any(e.startswith("/world/cell01") for e in entities)
    # an id in no input is refused; one in some inputs draws those
    assert invoke("view", a, b, "--rrd", rrd, "--tracks", "nope", "--no-observables").exit_code == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("")
    res = invoke("view", a, bad, "--rrd", rrd, "-o", report, "--no-observables", "--no-casa", "--no-modes")
    assert res.exit_code == 1 and "bad.csv" in res.stderr
    assert [r["source"] for r in json.loads(report.read_text())] == [str(a)]


def test_beat_kymographs_and_movies_per_source_and_track(exports, tmp_path):
    root, paths = exports
    ky, mv = tmp_path / "ky", tmp_path / "mv"
    plain = example_copy(tmp_path, "plain.csv", n_tracks=1, seconds=1)  # no centreline: reported, the others go on
    res = invoke("beat", *paths, plain, "--fps", "500", "--kymographs", ky, "--movie", mv, "--movie-every", "20",
                 "--format", "csv")
    assert res.exit_code == 1, res.output
    assert "plain.csv: no flagellum centreline" in res.stderr and "file skipped" in res.stderr
    assert sorted(p.name for p in ky.iterdir()) == ["a_human_human_kymograph.png", "b_human_human_kymograph.png"]
    assert sorted(p.name for p in mv.iterdir()) == ["a_human_human.mp4", "b_human_human.mp4"]
    assert all(p.stat().st_size > 1000 for p in [*ky.iterdir(), *mv.iterdir()])
    table = pd.read_csv(io.StringIO(res.stdout))
    assert list(table["source"]) == [str(p) for p in paths]
    # one movie file for several inputs: refused before any work
    res = invoke("beat", *paths, "--fps", "500", "--movie", tmp_path / "one.mp4")
    assert res.exit_code == 2 and "name a folder" in res.stderr
