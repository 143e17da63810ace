"""Regression tests for the hardening of the importers (issue 14 items 2, 4, 5, 8, 9, 11, 13).

Each test is one reproduction from the issue: the hostile or odd input, then what must happen
instead of a traceback or lost data.
"""
from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest
import scipy.io as sio

from spermtrack import Tracks
from spermtrack.io import read_tracks, validate, write_tracks
from spermtrack.io.matlab import mat_decompressed_bytes
from spermtrack.limits import MAX_JSON_DEPTH, json_depth, positive_finite
from _io_helpers import helix_frame, helix_tracks, trackmate_xml


def kinds(problems, severity=None):
    return {p.kind for p in problems if severity is None or p.severity == severity}


def four_tracks(tmp_path, scale_track=None, factor=1e299, meta=None):
    tr = helix_tracks(4, 120, 50.0)
    df = tr.data.copy()
    if scale_track is not None:
        m = df.track_id == scale_track
        df.loc[m, ["x", "y", "z"]] *= factor
    path = tmp_path / "t.csv"
    write_tracks(Tracks(df, {"fps": 50.0, **(meta or {})}), path)
    return path


# ---------------------------------------------------------------- item 2: one bad track
def test_huge_coordinates_in_one_track_are_refused_per_track_and_the_others_analysed(tmp_path):
    from spermtrack.observables import estimate

    tr = read_tracks(four_tracks(tmp_path, "cell2"))
    bad = [p for p in tr.problems if p.kind == "out_of_limits"]
    assert bad and {p.track_id for p in bad} == {"cell2"} and {p.column for p in bad} >= {"x"}
    assert sorted(tr.track_ids) == ["cell0", "cell1", "cell3"]
    out = estimate(tr, n_boot=10, beat_frequency=10.0)
    assert list(out.status) == ["ok"] * 3


def test_validate_reports_the_same_out_of_limit_cells(tmp_path):
    probs = validate(four_tracks(tmp_path, "cell2"))
    hits = [p for p in probs if p.kind == "out_of_limits"]
    assert hits and {p.track_id for p in hits} == {"cell2"} and all(p.severity == "error" for p in hits)


def test_a_batch_failure_becomes_the_failing_tracks_status_only():
    """Inside the analysis (past the importer): an exception on one track of a batch."""
    from spermtrack.observables import estimate

    tr = helix_tracks(4, 120, 50.0)
    df = tr.data.copy()
    df.loc[df.track_id == "cell1", ["x", "y", "z"]] *= 1e300  # built in memory: no importer in between
    out = estimate(Tracks(df, {"fps": 50.0}), n_boot=10, beat_frequency=10.0)
    st = dict(zip(out.track_id, out.status))
    assert st["cell1"].startswith("failed: ") and "Error" in st["cell1"]
    assert [st[k] for k in ("cell0", "cell2", "cell3")] == ["ok"] * 3


def test_casa_isolates_a_failing_track(monkeypatch):
    from spermtrack.casa import casa, driver

    tr = helix_tracks(3, 120, 50.0)
    real = driver._sampling_problem

    def flaky(t, index, fps):
        if index[0] >= 240:  # the rows of cell2
            raise np.linalg.LinAlgError("SVD did not converge")
        return real(t, index, fps)

    def stacked_fails(*a, **k):  # the stacked route fails for the group: it goes track by track
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(driver, "_sampling_problem", flaky)
    monkeypatch.setattr(driver, "stacked_parameters", stacked_fails)
    out = casa(tr, fps=50.0)
    st = dict(zip(out.track_id, out.casa_status))
    assert st["cell2"] == "failed: LinAlgError: SVD did not converge"
    assert not st["cell0"].startswith("failed") and np.isfinite(out.VCL_3d[out.track_id == "cell0"]).all()


def test_isolation_helpers():
    from spermtrack._isolation import batch_isolated, failure_status, map_isolated

    def batch(items):
        if 3 in list(items):
            raise ZeroDivisionError("boom")
        return [i * 10 for i in items]

    assert batch_isolated(batch, [1, 2, 3, 4], lambda i, e: failure_status(e)) == \
        [10, 20, "failed: ZeroDivisionError: boom", 40]
    assert batch_isolated(batch, np.arange(2), lambda i, e: None) == [0, 10]
    assert map_isolated(lambda i: 1 / i, [1, 0], lambda i, e: type(e).__name__) == [1.0, "ZeroDivisionError"]
    with pytest.raises(KeyboardInterrupt):  # only Exception is caught
        map_isolated(lambda i: (_ for _ in ()).throw(KeyboardInterrupt), [1], lambda i, e: None)


def test_beat_frequency_zero_in_a_sidecar_is_reported_and_not_used(tmp_path):
    path = four_tracks(tmp_path)
    side = path.with_name(path.name + ".meta.json")
    meta = json.loads(side.read_text())
    side.write_text(json.dumps({**meta, "beat_frequency_hz": 0}))
    tr = read_tracks(path)
    p = [p for p in tr.problems if p.kind == "sidecar_schema"]
    assert p and p[0].column == "beat_frequency_hz"
    assert tr.beat_frequency is None and len(tr) == 4


def test_tracks_refuse_unusable_metadata_numbers():
    df = helix_frame(20)
    for key, bad in [("beat_frequency_hz", 0), ("fps", float("inf")), ("fps", "fifty"), ("fps", -1),
                     ("flagellum_length_um", float("nan")), ("fps", True)]:
        with pytest.raises(ValueError, match=key):
            Tracks(df, {key: bad})
    assert Tracks(df, {"fps": None, "beat_frequency_hz": 12}).beat_frequency == 12


def test_estimate_refuses_a_zero_beat_frequency_argument():
    from spermtrack.observables import estimate

    with pytest.raises(ValueError, match="beat_frequency"):
        estimate(helix_tracks(1), beat_frequency=0.0)


# ---------------------------------------------------------------- item 4: ids as written
def test_ids_that_differ_in_blanks_stay_distinct_and_are_reported(tmp_path):
    p = tmp_path / "ids.csv"
    p.write_text('track_id,t,x,y\na,0,1,2\n a,0,1,2\n"\r0",0,1,2\n0,0,1,2\n1,0,1,2\n1.0,0,1,2\n', newline="")
    tr = read_tracks(p)
    assert sorted(tr.track_ids) == sorted(["a", " a", "\r0", "0", "1", "1.0"])
    amb = [p.message for p in tr.problems if p.kind == "ambiguous_track_id"]
    assert len(amb) == 3 and all(p.severity == "warning" for p in tr.problems if p.kind == "ambiguous_track_id")
    assert "duplicate_time" not in kinds(tr.problems)


@pytest.mark.parametrize("fmt", ["canonical", "generic"])
def test_na_null_none_nan_are_ids(tmp_path, fmt):
    p = tmp_path / "na.csv"
    p.write_text("track_id,t,x,y\nNA,0,1,2\nNA,1,1,2\nnull,0,1,2\nNone,0,1,2\nnan,0,1,2\n,0,1,2\n")
    tr = read_tracks(p, format=fmt)
    assert sorted(tr.track_ids) == ["NA", "None", "nan", "null"]
    assert len(tr.track("NA")) == 2
    miss = [p for p in tr.problems if p.kind == "missing_track_id"]
    assert len(miss) == 1 and miss[0].rows == "5"


def test_all_empty_ids_give_an_empty_table_with_problems(tmp_path):
    p = tmp_path / "noid.csv"
    p.write_text("track_id,t,x,y\n,0,1,2\n,1,1,2\n")
    tr = read_tracks(p)
    assert len(tr) == 0 and "missing_track_id" in kinds(tr.problems)


def test_ids_survive_a_round_trip(tmp_path):
    ids = ["NA", " a", "a", "1", "1.0", "x,y", 'q"uote', "ü"]
    df = pd.concat([helix_frame(5, track_id=i) for i in ids])
    write_tracks(Tracks(df, {"fps": 50.0}), tmp_path / "r.csv")
    assert sorted(read_tracks(tmp_path / "r.csv").track_ids) == sorted(ids)


# ---------------------------------------------------------------- item 5: convert reports like validate
def test_duplicate_times_are_reported_on_import_as_validate_does(tmp_path):
    df = helix_frame(10)
    df = pd.concat([df.iloc[:4], df.iloc[[3]], df.iloc[4:]])
    path = tmp_path / "dup.csv"
    df.to_csv(path, index=False)
    imp = [p for p in read_tracks(path).problems if p.kind == "duplicate_time"]
    val = [p for p in validate(path) if p.kind == "duplicate_time"]
    assert imp and val and imp[0].severity == val[0].severity == "error"
    assert imp[0].rows == val[0].rows == "4"
    assert len(read_tracks(path).data) == 11  # rows kept as written


def test_inf_cells_are_caught_on_import_and_by_validate(tmp_path):
    df = helix_frame(10)
    df.loc[2, "x"] = np.inf
    df.loc[4, "z"] = -np.inf
    path = tmp_path / "inf.csv"
    df.to_csv(path, index=False)
    tr = read_tracks(path)
    bad = {(p.column, p.rows) for p in tr.problems if p.kind == "non_finite"}
    assert bad == {("x", "2"), ("z", "4")}
    assert np.isfinite(tr.data["x"]).all() and len(tr.data) == 9
    assert {(p.column, p.rows) for p in validate(path) if p.kind == "non_finite"} == bad


@pytest.mark.parametrize("opt", [{"fps": float("inf")}, {"fps": 0.0}, {"fps": float("nan")},
                                 {"units": "px", "pixel_size_um": float("inf")},
                                 {"units": "px", "pixel_size_um": -2.0}])
def test_non_finite_frame_rate_or_pixel_size_is_refused(tmp_path, opt):
    p = tmp_path / "g.csv"
    p.write_text("cell,frame,PosX,PosY\na,0,1,2\na,1,2,3\n")
    with pytest.raises(ValueError, match="fps|pixel_size_um"):
        read_tracks(p, map="track_id=cell,x=PosX,y=PosY", **opt)


def test_positive_finite():
    assert positive_finite(2, "f") == 2.0 and positive_finite(None, "f") is None
    for bad in (0, -1, float("inf"), float("nan"), "3", True):
        with pytest.raises(ValueError, match="finite number > 0"):
            positive_finite(bad, "f")


# ---------------------------------------------------------------- item 8: hostile sidecars
def sidecar(tmp_path, text):
    path = tmp_path / "s.csv"
    helix_frame(10).to_csv(path, index=False)
    path.with_name("s.csv.meta.json").write_text(text)
    return path


def test_deeply_nested_sidecar_is_refused(tmp_path):
    path = sidecar(tmp_path, '{"a": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ValueError, match=f"nested .* deep; the limit is {MAX_JSON_DEPTH}"):
        read_tracks(path)
    with pytest.raises(ValueError, match="deep"):
        validate(path)


@pytest.mark.parametrize("text", ["[1]", '"um"', "3", "null"])
def test_non_object_sidecar_is_a_clear_error(tmp_path, text):
    with pytest.raises(ValueError, match="must be a JSON object"):
        read_tracks(sidecar(tmp_path, text))


@pytest.mark.parametrize("meta,key", [({"units": "um"}, "units"), ({"fps": "fifty"}, "fps"),
                                      ({"fps": -5}, "fps"), ({"units": {"length": "furlong"}}, "units"),
                                      ({"beat_frequency_hz": [1]}, "beat_frequency_hz")])
def test_wrong_types_in_a_sidecar_are_reported_and_left_out(tmp_path, meta, key):
    tr = read_tracks(sidecar(tmp_path, json.dumps({"species": "human", **meta})))
    p = [p for p in tr.problems if p.kind == "sidecar_schema"]
    assert [q.column for q in p] == [key]
    assert key not in tr.meta or key == "units" and tr.meta["units"] == {"length": "um", "time": "s"}
    assert tr.meta["species"] == "human" and len(tr.data) == 10


def test_json_depth_ignores_brackets_in_strings():
    assert json_depth('{"a": "[[[[{{{{", "b": [[1]]}') == 3
    assert json_depth('"\\"[[["') == 0


# ---------------------------------------------------------------- item 9: odd files
def test_header_only_file_is_an_empty_table_with_a_problem(tmp_path):
    p = tmp_path / "h.csv"
    p.write_text("track_id,t,x,y,z\n")
    tr = read_tracks(p)
    assert len(tr) == 0 and "no_rows" in kinds(tr.problems, "error")
    assert "no_rows" in kinds(validate(p))


def test_semicolon_decimal_comma_canonical_csv(tmp_path):
    p = tmp_path / "semi.csv"
    p.write_text("track_id;t;x;y;z\na;0,0;1,5;2,5;3,5\na;0,1;1,6;2,6;3,6\nb,1;0,0;-1,5;2;3\n")
    tr = read_tracks(p)
    assert sorted(tr.track_ids) == ["a", "b,1"]  # the id keeps its comma
    np.testing.assert_allclose(tr.track("a")[["t", "x", "y", "z"]].to_numpy(), [[0, 1.5, 2.5, 3.5], [.1, 1.6, 2.6, 3.6]])
    assert not kinds(validate(p), "error")


def test_xml_frame_interval_zero_is_reported_not_a_crash(tmp_path):
    df = helix_frame(20)
    path = trackmate_xml(tmp_path / "t.xml", df, fps=50.0, timeunits="frame")
    path.write_text(path.read_text().replace('timeinterval="0.02"', 'timeinterval="0"'))
    with pytest.raises(ValueError, match="frame rate"):
        read_tracks(path)  # no interval left and no fps: the usual clear error
    tr = read_tracks(path, fps=50.0)
    assert "bad_frame_interval" in kinds(tr.problems) and len(tr.data) == 20


def test_xml_doctype_and_entities_are_refused(tmp_path):
    p = tmp_path / "bomb.xml"
    p.write_text('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;">]>\n'
                 "<TrackMate><Model>&lol2;</Model></TrackMate>\n")
    with pytest.raises(ValueError, match="DOCTYPE"):
        read_tracks(p)


def test_compressed_mat_that_expands_past_the_limit_is_refused(tmp_path):
    p = tmp_path / "bomb.mat"
    sio.savemat(p, {"x": np.zeros(50_000_000, np.uint8), "y": np.zeros(3), "t": np.arange(3.0)},
                do_compression=True)
    assert os.path.getsize(p) < 200_000
    assert mat_decompressed_bytes(p) > 50_000_000
    with pytest.raises(ValueError, match="expand to more than 10000000 bytes"):
        read_tracks(p, max_bytes=10_000_000)


def test_ordinary_mat_is_within_the_limit(tmp_path):
    p = tmp_path / "ok.mat"
    sio.savemat(p, {"x": np.arange(5.0), "y": np.arange(5.0), "t": np.arange(5.0)}, do_compression=True)
    assert mat_decompressed_bytes(p) < 10_000
    assert len(read_tracks(p).data) == 5


# ---------------------------------------------------------------- item 11: per-row, not per-file
def test_latin1_canonical_csv_is_read(tmp_path):
    p = tmp_path / "l1.csv"
    p.write_bytes("track_id,t,x,y\nzelle_ä,0,1,2\nzelle_ä,1,2,3\n".encode("latin-1"))
    tr = read_tracks(p)
    assert tr.track_ids == ["zelle_ä"] and "encoding" in kinds(tr.problems, "info")
    assert not kinds(validate(p), "error")


def test_one_unterminated_quote_is_reported_per_row(tmp_path):
    p = tmp_path / "q.csv"
    p.write_text('track_id,t,x,y\na,0,1,2\n"b,1,1,2\na,1,2,3\na,2,3,4\n')
    tr = read_tracks(p)
    bad = [p for p in tr.problems if p.kind == "unparseable_row"]
    assert len(bad) == 1 and bad[0].rows == "1"
    assert len(tr.track("a")) == 3
    assert [p.rows for p in validate(p) if p.kind == "unparseable_row"] == ["1"]


def test_one_text_frame_in_xml_is_reported_per_spot(tmp_path):
    df = helix_frame(20)
    path = trackmate_xml(tmp_path / "t.xml", df, fps=50.0, timeunits="frame")
    text = path.read_text()
    path.write_text(text.replace('FRAME="5"', 'FRAME="five"', 1))
    tr = read_tracks(path)
    bad = [p for p in tr.problems if p.kind == "not_a_number" and p.column == "frame"]
    assert len(bad) == 1 and bad[0].n_rows == 1
    assert len(tr.data) == 19


# ---------------------------------------------------------------- item 13: FIFO
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs")
def test_a_fifo_as_input_is_refused_not_read(tmp_path):
    from spermtrack import lut

    fifo = tmp_path / "in.csv"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="FIFO"):
        read_tracks(fifo)
    with pytest.raises(ValueError, match="FIFO"):
        validate(fifo)
    with pytest.raises(lut.LUTError, match="FIFO"):
        lut.load(fifo)
    reg = tmp_path / "t.csv"
    helix_frame(5).to_csv(reg, index=False)
    os.mkfifo(tmp_path / "t.csv.meta.json")
    with pytest.raises(ValueError, match="FIFO"):
        read_tracks(reg)


# ---------------------------------------------------------------- found by the fuzz suite
def test_validate_with_several_empty_track_ids(tmp_path):
    p = tmp_path / "e.csv"
    p.write_text("track_id,t,x,y\n,0,1,2\n,1,1,2\na,0,1,2\n")
    miss = [q for q in validate(p) if q.kind == "missing_value" and q.column == "track_id"]
    assert len(miss) == 1 and miss[0].rows == "0-1" and miss[0].track_id is None


def test_an_id_with_a_carriage_return_survives_a_csv_round_trip(tmp_path):
    df = pd.concat([helix_frame(4, track_id="0\r"), helix_frame(4, track_id="0")])
    write_tracks(Tracks(df, {"fps": 50.0}), tmp_path / "cr.csv")
    tr = read_tracks(tmp_path / "cr.csv")
    assert sorted(tr.track_ids) == ["0", "0\r"] and len(tr.data) == 8


def test_analyze_a_file_with_a_header_and_no_rows(tmp_path):
    from spermtrack.analysis import analyze

    p = tmp_path / "h.csv"
    p.write_text("track_id,t,x,y,z\n")
    out = analyze(read_tracks(p), n_boot=5)
    assert len(out) == 0 and "track_id" in out.columns


def test_import_options_on_a_canonical_file_keep_its_sidecar(tmp_path):
    """``read_tracks(canonical, units=...)`` re-reads it as a generic table: the sidecar still counts."""
    path = four_tracks(tmp_path, meta={"beat_frequency_hz": 12.0, "species": "human"})
    tr = read_tracks(path, units="mm")
    assert tr.fps == 50.0 and tr.beat_frequency == 12.0 and tr.meta["species"] == "human"
    assert tr.meta["source_format"] == "generic" and tr.meta["units"] == {"length": "um", "time": "s"}
    np.testing.assert_allclose(tr.data["x"].to_numpy(), read_tracks(path).data["x"].to_numpy() * 1000)


def test_write_tracks_is_atomic(tmp_path, monkeypatch):
    """A write that fails half-way leaves the previous table and sidecar as they were, and no temp files."""
    path = four_tracks(tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    tr = read_tracks(path).subset(["cell0"])
    tr.meta["bad"] = object()  # not JSON-serialisable

    with pytest.raises(TypeError):
        write_tracks(tr, path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_an_unusable_per_track_beat_frequency_is_that_tracks_status():
    from spermtrack.observables import estimate

    out = estimate(helix_tracks(3, 120, 50.0), n_boot=10, beat_frequency={"cell0": 10.0, "cell1": 0.0,
                                                                         "cell2": float("inf")})
    st = dict(zip(out.track_id, out.status))
    assert st["cell0"] == "ok"
    assert all("not a finite number > 0" in st[k] and "Error" not in st[k] for k in ("cell1", "cell2"))
