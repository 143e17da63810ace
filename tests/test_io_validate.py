"""Validation report (Python and CLI): kinds, rows, exit codes, chunking, schema as the one source of truth."""
import copy
import json

import numpy as np
import pandas as pd
from typer.testing import CliRunner

import spermtrack.schema as schema
from spermtrack import Tracks
from spermtrack.cli import app
from spermtrack.io import validate, write_tracks
from spermtrack.orientation import QUAT_COLUMNS

from _io_helpers import helix_tracks

runner = CliRunner()


def _dirty() -> Tracks:
    df = helix_tracks(3, n=40).data.copy()
    a = df.index[df.track_id == "cell0"]
    df.loc[a[5], "t"] = df.loc[a[4], "t"]               # duplicate time
    df = df.drop(index=a[20:25])                         # gap
    df.loc[a[30], QUAT_COLUMNS] *= 1.03                  # non-unit quaternion (warning)
    df.loc[a[31], "z"] = np.nan                          # empty optional cell
    single = pd.DataFrame({"track_id": ["lonely"], "t": [0.0], "x": [1.0], "y": [1.0], "z": [0.0],
                           "qw": [1.0], "qx": [0.0], "qy": [0.0], "qz": [0.0]})
    return Tracks(pd.concat([df, single], ignore_index=True), {"fps": 50.0})


def _keys(problems):
    return {(p.kind, p.severity, p.track_id, p.rows) for p in problems}


def test_clean_table_has_no_problems():
    assert validate(helix_tracks()) == []


def test_data_problems_with_track_rows_and_reason():
    got = _keys(validate(_dirty()))
    assert ("duplicate_time", "error", "cell0", "5") in got
    # rows are positions in the table (5 rows were dropped before row 20); the duplicate at 5
    # makes the next step twice as long: a gap too
    assert ("gap", "warning", "cell0", "6,20") in got
    assert ("quaternion_norm", "warning", "cell0", "25") in got
    assert ("missing_value", "warning", "cell0", "26") in got
    assert ("single_sample", "warning", "lonely", "115") in got
    assert not any(k[2] in ("cell1", "cell2") for k in got)


def test_chunked_file_validation_equals_in_memory(tmp_path):
    tr = _dirty()
    path = write_tracks(tr, tmp_path / "d.csv")
    whole = _keys(validate(tr))
    for chunksize in (7, 1000):
        assert _keys(validate(path, chunksize=chunksize)) == whole
    pq = write_tracks(tr, tmp_path / "d.parquet")
    assert _keys(validate(pq, chunksize=11)) == whole


def test_schema_problems(tmp_path):
    df = helix_tracks(1, n=5).data.drop(columns=["qz", "y"]).assign(speed=1.0)
    df.to_csv(tmp_path / "s.csv", index=False)
    got = {(p.kind, p.column) for p in validate(tmp_path / "s.csv")}
    assert {("missing_column", "y"), ("incomplete_group", "qw,qx,qy"), ("unknown_column", "speed")} <= got


def test_columns_come_from_the_schema_json(monkeypatch):
    """Adding a required field to the schema is enough for validation to demand it."""
    original = schema.load_schema("tracks")
    patched = copy.deepcopy(original)
    patched["fields"].append({"name": "focus", "type": "number", "constraints": {"required": True}})
    real = schema.load_schema
    monkeypatch.setattr(schema, "load_schema", lambda name: patched if name == "tracks" else real(name))
    got = {(p.kind, p.column) for p in validate(helix_tracks(1))}
    assert ("missing_column", "focus") in got


def test_cli_exit_codes_and_formats(tmp_path):
    clean = write_tracks(helix_tracks(), tmp_path / "ok.csv")
    dirty = write_tracks(_dirty(), tmp_path / "bad.csv")
    assert runner.invoke(app, ["validate", str(clean)]).exit_code == 0
    res = runner.invoke(app, ["validate", str(dirty), "--json"])
    assert res.exit_code == 1
    records = json.loads(res.stdout)
    assert {"severity", "kind", "track_id", "rows", "message"} <= set(records[0])
    assert any(r["kind"] == "duplicate_time" and r["rows"] == "5" for r in records)
    res = runner.invoke(app, ["validate", str(dirty), "--format", "csv"])
    assert res.exit_code == 1 and res.stdout.startswith("severity,kind")
    assert runner.invoke(app, ["validate", str(tmp_path / "missing.csv")]).exit_code == 2
    (tmp_path / "junk.mat").write_bytes(b"not a mat file at all")
    assert runner.invoke(app, ["validate", str(tmp_path / "junk.mat")]).exit_code == 2
    res = runner.invoke(app, ["validate", str(clean), "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout) == []


def test_cli_fail_on_error_ignores_warnings(tmp_path):
    tr = helix_tracks(1)
    df = tr.data.drop(index=range(10, 14))                   # a gap: warning only
    path = write_tracks(Tracks(df, tr.meta), tmp_path / "g.csv")
    assert runner.invoke(app, ["validate", str(path)]).exit_code == 1
    assert runner.invoke(app, ["validate", str(path), "--fail-on", "error"]).exit_code == 0


def test_cli_convert_generic_with_map(tmp_path):
    df = helix_tracks(2).data
    src = pd.DataFrame({"Cell": df.track_id, "Slice": np.rint(df.t * 50).astype(int), "PosX": df.x / 1e3,
                        "PosY": df.y / 1e3, "PosZ": df.z / 1e3})
    src.to_csv(tmp_path / "lab.csv", index=False)
    out = tmp_path / "out.csv"
    res = runner.invoke(app, ["convert", str(tmp_path / "lab.csv"), "-o", str(out), "--map",
                              "track_id=Cell,frame=Slice,x=PosX,y=PosY,z=PosZ", "--fps", "50", "--units", "mm"])
    assert res.exit_code == 0, res.output
    meta = json.loads((tmp_path / "out.csv.meta.json").read_text())
    assert meta["source_units"]["length"] == "mm" and meta["fps"] == 50.0
    assert runner.invoke(app, ["validate", str(out)]).exit_code == 0
    back = pd.read_csv(out)
    np.testing.assert_allclose(back[["x", "y", "z"]], df[["x", "y", "z"]], atol=1e-9)
    bad = runner.invoke(app, ["convert", str(tmp_path / "lab.csv"), "-o", str(out), "--map", "x=Nope"])
    assert bad.exit_code == 2 and "Nope" in bad.output
