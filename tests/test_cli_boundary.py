"""One CLI boundary: exit codes, one-line errors, no lost input, literal ids (issue 14 reproductions)."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from _cli_helpers import digest, example_copy, invoke


def _one_line_error(res, code: int = 2) -> str:
    assert res.exit_code == code, res.output
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("error:")]
    assert len(errors) == 1, res.stderr
    assert "Traceback" not in res.output
    return errors[0]


# ---- item 1: -o onto an input is refused before any work, for every command --------------------
@pytest.mark.parametrize("command", [["analyze", "--n-boot", "1"], ["casa"], ["validate"], ["classify"],
                                     ["infer-asymmetry", "--n-boot", "1"]])
def test_output_onto_the_input_is_refused(tmp_path, command):
    path = example_copy(tmp_path, n_tracks=1, seconds=2)
    before = digest(path, str(path) + ".meta.json")
    res = invoke(command[0], path, *command[1:], "-o", path)
    assert "would overwrite the input" in _one_line_error(res)
    res = invoke(command[0], path, *command[1:], "-o", str(path) + ".meta.json")  # nor its sidecar
    assert "would overwrite the input" in _one_line_error(res)
    assert digest(path, str(path) + ".meta.json") == before


def test_convert_and_view_onto_the_input_are_refused(tmp_path):
    path = example_copy(tmp_path, n_tracks=1, seconds=2)
    before = digest(path)
    assert "would overwrite" in _one_line_error(invoke("convert", path, "-o", path))
    report = tmp_path / "r.csv"
    assert "would overwrite" in _one_line_error(invoke("view", path, "--rrd", tmp_path / "x.rrd", "-o", path))
    assert not report.exists() and not (tmp_path / "x.rrd").exists()
    assert digest(path) == before


# ---- item 7: -o into a missing directory or onto a directory ------------------------------------
def test_output_into_missing_directory_or_onto_directory(tmp_path):
    path = example_copy(tmp_path, n_tracks=1, seconds=2)
    assert "does not exist" in _one_line_error(invoke("casa", path, "-o", tmp_path / "nope" / "out.csv"))
    assert "is a directory" in _one_line_error(invoke("casa", path, "-o", tmp_path))
    # convert -o DIR writes DIR/<stem>.csv: here that is the input itself, refused
    assert "would overwrite the input" in _one_line_error(invoke("convert", path, "-o", tmp_path))
    assert not (tmp_path / "nope").exists()


def test_output_is_atomic_and_carries_units(tmp_path):
    path = example_copy(tmp_path, n_tracks=2, seconds=3)
    out = tmp_path / "casa.csv"
    res = invoke("casa", path, "-o", out)
    assert res.exit_code == 0, res.output
    side = json.loads((tmp_path / "casa.csv.meta.json").read_text())
    assert side["units"]["VCL_3d"] == "um/s" and side["columns"][0] == "track_id"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left behind
    df = pd.read_csv(out)
    assert list(df["casa_status_code"]) == ["ok", "ok"]


# ---- item 3: the beat frequency override applies to any format -----------------------------------
def test_beat_frequency_override_on_canonical_files(tmp_path):
    path = example_copy(tmp_path, n_tracks=1, seconds=3)
    res = invoke("analyze", path, "--beat-frequency", "10", "--n-boot", "2", "--format", "json")
    assert res.exit_code in (0, 1), res.output
    row = json.loads(res.stdout)[0]
    assert row["beat_frequency_hz"] == 10 and row["beat_frequency_source"] != "estimated"
    res = invoke("infer-asymmetry", path, "--beat-hz", "10", "--n-boot", "2", "--format", "json")
    assert res.exit_code in (0, 1), res.output
    assert json.loads(res.stdout)[0]["track_id"] == "cell01"
    res = invoke("validate", path, "--beat-frequency", "12")
    assert res.exit_code in (0, 1), res.output
    out = tmp_path / "c.csv"
    res = invoke("convert", path, "--beat-frequency", "12", "-o", out)
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "c.csv.meta.json").read_text())["beat_frequency_hz"] == 12


# ---- item 12: convert --units on a canonical file keeps the sidecar ------------------------------
def test_convert_units_keeps_the_sidecar(tmp_path):
    path = example_copy(tmp_path, n_tracks=1, seconds=2)
    out = tmp_path / "c.csv"
    res = invoke("convert", path, "--units", "um", "-o", out)
    assert res.exit_code == 0, res.output
    meta = json.loads((tmp_path / "c.csv.meta.json").read_text())
    assert meta["fps"] == 50 and meta["beat_frequency_hz"] == 10
    # a real conversion: positions change by the factor, fps and beat frequency are still there
    res = invoke("convert", path, "--units", "mm", "-o", tmp_path / "mm.csv")
    assert res.exit_code in (0, 1), res.output
    meta = json.loads((tmp_path / "mm.csv.meta.json").read_text())
    assert meta["fps"] == 50 and meta["beat_frequency_hz"] == 10
    a, b = pd.read_csv(path), pd.read_csv(tmp_path / "mm.csv")
    assert b["x"].to_numpy() == pytest.approx(1000 * a["x"].to_numpy(), rel=1e-12)


# ---- item 10: arguments validated by type ----------------------------------------------------------
@pytest.mark.parametrize("args, needle", [
    (["analyze", "F", "--ci", "1.5"], "--ci"),
    (["analyze", "F", "--ci", "0"], "--ci"),
    (["analyze", "F", "--n-boot", "-5"], "--n-boot"),
    (["infer-asymmetry", "F", "--n-boot", "-1"], "--n-boot"),
    (["infer-asymmetry", "F", "--n-boot", "2.5"], "--n-boot"),
    (["analyze", "F", "--fps", "0"], "--fps"),
    (["analyze", "F", "--fps", "nan"], "--fps"),
    (["casa", "F", "--fps", "inf"], "--fps"),
    (["casa", "F", "--window-s", "-1"], "--window-s"),
    (["classify", "F", "--min-confidence", "2"], "--min-confidence"),
    (["analyze", "F", "--beat-frequency", "nan"], "--beat-frequency"),
    (["analyze", "F", "--window-beats", "0"], "--window-beats"),
    (["simulate", "--B", "nan"], "--B"),
    (["simulate", "--beats", "1e12"], "limit"),
    (["simulate", "--fps", "1e9", "--duration-s", "1e3", "--beat-frequency", "10"], "limit"),
    (["build-lut", "--k", "nan", "-o", "O/l.parquet"], "--k"),
    (["build-lut", "--k", "inf", "-o", "O/l.parquet"], "--k"),
    (["casa", "F", "--mode", "fast"], "--mode"),
    (["analyze", "F", "--units", "furlong"], "--units"),
    (["casa", "F", "--species", "cat"], "--species"),
    (["casa", "F", "--species", "custom"], "--beat-band"),
    (["analyze", "F", "--max-gap-frames", "-1"], "--max-gap-frames"),
    (["analyze", "F", "--no-condition", "--smooth-hz", "5"], "--no-condition"),
])
def test_unusable_arguments_exit_2_with_one_line(tmp_path, args, needle):
    path = example_copy(tmp_path, n_tracks=1, seconds=2)
    args = [str(path) if a == "F" else a.replace("O/", f"{tmp_path}/") for a in args]
    line = _one_line_error(invoke(*args))
    assert needle in line


def test_unknown_option_and_missing_file_one_line(tmp_path):
    assert "--frobnicate" in _one_line_error(invoke("casa", tmp_path / "x.csv", "--frobnicate"))
    assert "no such file" in _one_line_error(invoke("casa", tmp_path / "x.csv"))
    assert "no file matches" in _one_line_error(invoke("casa", str(tmp_path / "*.csv")))


# ---- the boundary: an unexpected exception is one line (and a traceback only on request) ----------
def test_unexpected_exception_is_one_line_exit_2(tmp_path, monkeypatch):
    import spermtrack.casa

    def boom(*a, **k):
        raise RuntimeError("boom [/x] inside")

    monkeypatch.setattr(spermtrack.casa, "casa", boom)
    path = example_copy(tmp_path, n_tracks=1, seconds=2)
    line = _one_line_error(invoke("casa", path))
    assert "RuntimeError: boom [/x] inside" in line
    res = invoke("casa", path, env={"SPERMTRACK_DEBUG": "1"})
    assert res.exit_code == 2 and "Traceback" in res.stderr


# ---- item 6: ids and paths print literally; control characters escaped; no wrapping ---------------
def test_markup_and_escape_sequences_in_ids_and_paths(tmp_path):
    folder = tmp_path / "dir [" / "x] [s]"  # the path reads "dir [/x] [s]"
    folder.mkdir(parents=True)
    ids = ["a[/x]", "b [um]", "c:b:c", "d\x1b[31mred"]
    path = example_copy(folder, name="t [um].csv", n_tracks=4, seconds=1.5, ids=ids)
    res = invoke("casa", path, "--format", "table")
    assert res.exit_code in (0, 1), res.output
    out = res.stdout
    for literal in ["a[/x]", "b [um]", "c:b:c", "d\\x1b[31mred"]:
        assert literal in out, (literal, out)
    assert "\x1b" not in res.output
    res = invoke("classify", path, "--format", "json")
    assert {r["track_id"] for r in json.loads(res.stdout)} == set(ids)  # data keep their ids exactly
    assert "t [um].csv" in res.stderr and "[/x]" in res.stderr


def test_messages_do_not_wrap(tmp_path):
    deep = tmp_path / ("very_long_directory_name_" * 6)
    deep.mkdir()
    res = invoke("casa", deep / "missing.csv")
    line = _one_line_error(res)
    assert str(deep) in line and len(line) > 120


def test_header_only_file_and_fifo(tmp_path):
    import os

    header = tmp_path / "h.csv"
    header.write_text("track_id,t,x,y,z\n")
    for command in (["analyze", "--n-boot", "1"], ["classify"], ["casa"], ["infer-asymmetry", "--n-boot", "1"]):
        assert "no tracks" in _one_line_error(invoke(command[0], header, *command[1:]))
    fifo = tmp_path / "f.csv"
    os.mkfifo(fifo)
    assert "not a regular file" in _one_line_error(invoke("analyze", fifo))  # refused, never read (no hang)
