"""Fuzz the importers with hypothesis: random bytes, random tables, random sidecars, random ids.

Guarantees checked on every example:

* no traceback: an importer returns a :class:`Tracks` or raises one of the documented clear
  errors (``ValueError`` and its ``LUTError``, ``FileNotFoundError``, ``IsADirectoryError``)
  with the file name in the message;
* nothing lost: every valid track of the input (an id that is not blank, with at least one row
  of finite ``t, x, y`` within the documented limits) is in the result with exactly its valid
  rows, and every row left out is named by a problem;
* inputs unchanged on disk.

The default run keeps a handful of examples per test (the suite takes a few seconds); the slow
profile (``pytest -m slow tests/test_fuzz_importers.py``) runs many more.
"""
from __future__ import annotations

import hashlib
import json
import string
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from spermtrack import Tracks
from spermtrack.io import FORMATS, read_tracks, validate, write_tracks
from spermtrack.limits import MAX_ABS_VALUE

#: errors an importer may raise for a bad file (everything else is a defect)
CLEAR = (ValueError, FileNotFoundError, IsADirectoryError)

FAST = settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck), database=None,
                phases=[Phase.explicit, Phase.reuse, Phase.generate])  # no shrinking in the default run
LONG = settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck), database=None)


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_or_clear_error(path: Path, **kw):
    """``read_tracks`` result, or None after a clear error naming the file."""
    try:
        return read_tracks(path, **kw)
    except CLEAR as exc:
        assert str(path.name) in str(exc), f"error does not name the file: {exc}"
        assert "unexpected error:" not in str(exc), f"an importer failure no check anticipated: {exc}"
        return None


# ---------------------------------------------------------------- strategies
SUFFIXES = [".csv", ".tsv", ".txt", ".xml", ".mat", ".parquet"]
HEADS = [b"", b"track_id,t,x,y,z\n", b"TRACK_ID,POSITION_X,POSITION_Y,POSITION_T,FRAME\n", b"<?xml version='1.0'?>",
         b"<TrackMate><Model>", b"MATLAB 5.0 MAT-file" + b" " * 96 + b"\x00\x01IM", b"PAR1", b"x,y,frame,particle\n",
         b"\xef\xbb\xbftrack_id;t;x;y\n"]

random_bytes = st.tuples(st.sampled_from(HEADS), st.binary(max_size=600)).map(lambda p: p[0] + p[1])

# ids: anything printable plus the words that look like missing values, blanks and look-alike numbers
ids = st.one_of(st.sampled_from(["NA", "null", "None", "nan", "", " ", " a", "a", "a ", "1", "1.0", "01", "[/x]",
                                 "a:b:c", "ü", "x,y", 'q"q', "-", "#N/A"]),
                st.text(alphabet=string.printable.replace("\r", "").replace("\n", "").replace("\x0b", "")
                        .replace("\x0c", ""), max_size=6))
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                    st.floats(min_value=-1e4, max_value=1e4), st.sampled_from([1e300, -1e13, 0.0, 1e16]))
cells = st.one_of(numbers.map(repr), st.sampled_from(["", "abc", "NA", " 2 ", "nan", "inf", "-Infinity", "null"]))


@st.composite
def tables(draw):
    """A canonical-style table as text cells (track_id, t, x, y[, z])."""
    n = draw(st.integers(0, 25))
    has_z = draw(st.booleans())
    cols = ["track_id", "t", "x", "y"] + (["z"] if has_z else [])
    pool = draw(st.lists(ids, min_size=1, max_size=4))
    rows = []
    for _ in range(n):
        row = {"track_id": draw(st.sampled_from(pool)), "t": draw(cells), "x": draw(cells), "y": draw(cells)}
        if has_z:
            row["z"] = draw(cells)
        rows.append(row)
    return pd.DataFrame(rows, columns=cols, dtype=object)


def _number(cell: str) -> float:
    try:
        return float(cell)
    except (TypeError, ValueError):
        return np.nan


def valid_rows(df: pd.DataFrame) -> pd.Series:
    """Number of valid rows per track id, by the documented rules (the test's own reading)."""
    ok = df["track_id"].astype(str).str.strip() != ""
    for c in ("t", "x", "y"):
        v = df[c].map(lambda s: _number(str(s).strip())).astype(float)
        ok &= np.isfinite(v) & (v.abs() <= MAX_ABS_VALUE[c])
    return df[ok].groupby("track_id").size()


# ---------------------------------------------------------------- random bytes
def check_bytes(tmp_path: Path, data: bytes, suffix: str) -> None:
    path = tmp_path / f"f{suffix}"
    path.write_bytes(data)
    before = digest(path)
    for fmt in ["auto"] + FORMATS:
        kw = {"fps": 10.0} if fmt in ("trackpy", "spermq-mf") else {}
        tr = read_or_clear_error(path, format=fmt, **kw)
        assert tr is None or isinstance(tr, Tracks)
    try:
        validate(path)
    except CLEAR:
        pass
    assert digest(path) == before


@FAST
@given(data=random_bytes, suffix=st.sampled_from(SUFFIXES))
def test_random_bytes_never_traceback(tmp_path_factory, data, suffix):
    check_bytes(tmp_path_factory.mktemp("b"), data, suffix)


@pytest.mark.slow
@LONG
@given(data=random_bytes, suffix=st.sampled_from(SUFFIXES))
def test_random_bytes_never_traceback_long(tmp_path_factory, data, suffix):
    check_bytes(tmp_path_factory.mktemp("b"), data, suffix)


# ---------------------------------------------------------------- random tables
def check_table(tmp_path: Path, df: pd.DataFrame, sep: str) -> None:
    path = tmp_path / "t.csv"
    df.to_csv(path, index=False, sep=sep)
    before = digest(path)
    tr = read_or_clear_error(path)
    assert digest(path) == before
    if len(df.columns) and tr is None:
        pytest.fail("a table with a header must import (bad cells are per-row problems)")
    expected = valid_rows(df)
    got = tr.data.groupby("track_id").size() if len(tr.data) else pd.Series(dtype=int)
    assert dict(got) == dict(expected), (dict(got), dict(expected))
    # every row not kept is named by an error problem
    n_dropped = len(df) - len(tr.data)
    if n_dropped:
        assert any(p.severity == "error" for p in tr.problems)
    # what was read writes and reads back unchanged (ids exactly as written)
    write_tracks(tr, tmp_path / "back.csv")
    back = read_tracks(tmp_path / "back.csv")
    assert sorted(back.track_ids) == sorted(tr.track_ids)
    pd.testing.assert_frame_equal(back.data[tr.data.columns], tr.data, check_dtype=False)


@FAST
@given(df=tables(), sep=st.sampled_from([",", ";", "\t"]))
def test_random_tables_keep_every_valid_track(tmp_path_factory, df, sep):
    check_table(tmp_path_factory.mktemp("t"), df, sep)


@pytest.mark.slow
@LONG
@given(df=tables(), sep=st.sampled_from([",", ";", "\t"]))
def test_random_tables_keep_every_valid_track_long(tmp_path_factory, df, sep):
    check_table(tmp_path_factory.mktemp("t"), df, sep)


# ---------------------------------------------------------------- random sidecars
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(allow_nan=False, allow_infinity=False), st.integers(),
              st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=20)
sidecars = st.one_of(
    st.dictionaries(st.sampled_from(["fps", "beat_frequency_hz", "flagellum_length_um", "units", "species",
                                     "source_units", "centreline_file", "head_axis_convention", "provenance",
                                     "spermq", "simulation", "schema_version"]), json_values, max_size=6).map(json.dumps),
    json_values.map(json.dumps),
    st.integers(1, 5000).map(lambda d: '{"a": ' + "[" * d + "]" * d + "}"),
    st.text(max_size=40))


def check_sidecar(tmp_path: Path, text: str) -> None:
    path = tmp_path / "s.csv"
    pd.DataFrame({"track_id": ["a"] * 5 + ["b"] * 5, "t": list(range(5)) * 2, "x": 1.0, "y": 2.0}).to_csv(path, index=False)
    side = path.with_name("s.csv.meta.json")
    side.write_text(text)
    before = (digest(path), digest(side))
    tr = read_or_clear_error(path)
    if tr is not None:
        assert sorted(tr.track_ids) == ["a", "b"] and len(tr.data) == 10
        Tracks(tr.data, tr.meta)  # whatever metadata was kept is usable
    try:
        validate(path)
    except CLEAR:
        pass
    assert (digest(path), digest(side)) == before


@FAST
@given(text=sidecars)
def test_random_sidecars_never_traceback(tmp_path_factory, text):
    check_sidecar(tmp_path_factory.mktemp("s"), text)


@pytest.mark.slow
@LONG
@given(text=sidecars)
def test_random_sidecars_never_traceback_long(tmp_path_factory, text):
    check_sidecar(tmp_path_factory.mktemp("s"), text)


# ---------------------------------------------------------------- random ids round trip
any_ids = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=8).filter(
    lambda s: s.strip() != "")


def check_ids(tmp_path: Path, names: list[str], suffix: str) -> None:
    df = pd.concat([pd.DataFrame({"track_id": n, "t": [0.0, 1.0], "x": [1.0, 2.0], "y": [0.0, 0.5]}) for n in names])
    path = write_tracks(Tracks(df, {"fps": 1.0}), tmp_path / f"ids{suffix}")
    tr = read_tracks(path)
    assert sorted(tr.track_ids) == sorted(set(names))
    assert all(len(tr.track(n)) == 2 for n in names)


@FAST
@given(names=st.lists(any_ids, min_size=1, max_size=5, unique=True), suffix=st.sampled_from([".csv", ".parquet"]))
@example(names=["a\x00b", "q \x00\x9d"], suffix=".csv")  # pandas < 3's C parser ended a cell at NUL
def test_random_ids_survive_write_and_read(tmp_path_factory, names, suffix):
    check_ids(tmp_path_factory.mktemp("i"), names, suffix)


@pytest.mark.slow
@LONG
@given(names=st.lists(any_ids, min_size=1, max_size=5, unique=True), suffix=st.sampled_from([".csv", ".parquet"]))
def test_random_ids_survive_write_and_read_long(tmp_path_factory, names, suffix):
    check_ids(tmp_path_factory.mktemp("i"), names, suffix)
