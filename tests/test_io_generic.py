"""Generic CSV/TSV with column maps and units; trackpy DataFrames and CSVs."""
import numpy as np
import pandas as pd
import pytest

from spermtrack.io import from_dataframe, from_trackpy, read_tracks, validate
from spermtrack.io.generic import parse_map

from _io_helpers import helix_frame


def _lab_table(n=40, fps=50.0):
    df = pd.concat([helix_frame(n, fps, "7"), helix_frame(n, fps, "9", offset=(20, 0, 0))], ignore_index=True)
    return df


def test_parse_map_string_and_errors():
    assert parse_map("x=PosX, y=PosY,track_id=Cell") == {"x": "PosX", "y": "PosY", "track_id": "Cell"}
    with pytest.raises(ValueError, match="canonical=source"):
        parse_map("x:PosX")
    with pytest.raises(ValueError, match="unknown canonical"):
        parse_map("speed=V")


@pytest.mark.parametrize("unit,factor", [("um", 1.0), ("mm", 1e-3), ("nm", 1e3)])
def test_generic_map_units_and_frame_time(tmp_path, unit, factor):
    df = _lab_table()
    src = pd.DataFrame({"Cell": df["track_id"], "Slice": np.rint(df["t"] * 50).astype(int),
                        "PosX": df["x"] * factor, "PosY": df["y"] * factor, "PosZ": df["z"] * factor})
    src.to_csv(tmp_path / "lab.csv", index=False)
    tr = read_tracks(tmp_path / "lab.csv", map="track_id=Cell,frame=Slice,x=PosX,y=PosY,z=PosZ", fps=50.0, units=unit)
    assert tr.meta["source_format"] == "generic" and tr.meta["source_units"]["length"] == unit
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], df[["x", "y", "z"]], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(tr.data["t"], df["t"], atol=1e-12)
    assert tr.track_ids == ["7", "9"] and tr.fps == 50.0


def test_pixels_need_pixel_size(tmp_path):
    df = _lab_table()
    src = pd.DataFrame({"track": df["track_id"], "t": df["t"], "x": df["x"] / 0.25, "y": df["y"] / 0.25})
    src.to_csv(tmp_path / "px.csv", index=False)
    with pytest.raises(ValueError, match="pixel size"):
        read_tracks(tmp_path / "px.csv", units="px")
    tr = read_tracks(tmp_path / "px.csv", units="px", pixel_size_um=0.25)
    np.testing.assert_allclose(tr.data[["x", "y"]], df[["x", "y"]], atol=1e-9)


def test_header_units_tsv_decimal_comma_latin1(tmp_path):
    df = _lab_table(10)
    lines = ["Track\tTime [ms]\tX [mm]\tY [µm]\tZ [µm]"]
    for r in df.itertuples():
        lines.append("\t".join([r.track_id, f"{r.t * 1000:.6f}", f"{r.x / 1000:.9f}", f"{r.y:.6f}", f"{r.z:.6f}"]).replace(".", ","))
    (tmp_path / "lab.tsv").write_bytes(("\n".join(lines) + "\n").encode("latin-1"))
    tr = read_tracks(tmp_path / "lab.tsv")
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], df[["x", "y", "z"]], atol=1e-5)
    np.testing.assert_allclose(tr.data["t"], df["t"], atol=1e-8)
    mixed = [p for p in tr.problems if p.kind == "mixed_units"]
    assert len(mixed) == 1 and mixed[0].severity == "warning"


def test_wrong_units_are_clear_errors(tmp_path):
    _lab_table(5)[["track_id", "t", "x", "y"]].to_csv(tmp_path / "a.csv", index=False)
    with pytest.raises(ValueError, match="unknown length unit 'furlong'"):
        read_tracks(tmp_path / "a.csv", format="generic", units="furlong")
    with pytest.raises(ValueError, match="frame rate"):
        read_tracks(tmp_path / "a.csv", format="generic", map="frame=t", time_units="frame")


def test_missing_mapped_column_names_file_and_columns(tmp_path):
    _lab_table(5)[["track_id", "t", "x", "y"]].to_csv(tmp_path / "a.csv", index=False)
    with pytest.raises(ValueError, match=r"a\.csv.*'PosZ'.*not found"):
        read_tracks(tmp_path / "a.csv", map={"z": "PosZ"})
    pd.DataFrame({"id": ["1"], "a": [1.0]}).to_csv(tmp_path / "b.csv", index=False)
    with pytest.raises(ValueError, match="no time column"):
        read_tracks(tmp_path / "b.csv")


def test_duplicate_frames_and_empty_cells_reported(tmp_path):
    df = _lab_table(20)
    src = pd.DataFrame({"particle": df["track_id"], "frame": np.rint(df["t"] * 50).astype(int), "x": df["x"], "y": df["y"]})
    src.loc[5, "frame"] = src.loc[4, "frame"]       # duplicate frame in track 7
    src.loc[8, "x"] = np.nan                        # empty cell
    src.loc[25, "particle"] = None                  # row without a track
    src.to_csv(tmp_path / "tp.csv", index=False)
    tr = read_tracks(tmp_path / "tp.csv", fps=50.0)
    assert tr.meta["source_format"] == "trackpy"
    assert len(tr.data) == 40 - 2
    got = {(p.kind, p.track_id, p.rows) for p in validate(tr)}
    assert ("missing_value", "7", "8") in got and ("missing_track_id", None, "25") in got
    assert ("duplicate_time", "7", "5") in got


def test_from_trackpy_dataframe_pixels():
    df = _lab_table(15)
    tp = pd.DataFrame({"x": df["x"] / 0.5, "y": df["y"] / 0.5, "z": df["z"] / 0.5, "mass": 1.0,
                       "frame": np.rint(df["t"] * 50).astype(int), "particle": df["track_id"].astype(int)})
    tr = from_trackpy(tp, fps=50.0, units="px", pixel_size_um=0.5)
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], df[["x", "y", "z"]], atol=1e-9)
    assert tr.meta["source_format"] == "trackpy" and tr.meta["source_units"]["pixel_size_um"] == 0.5
    with pytest.raises(ValueError, match="particle"):
        from_trackpy(tp.drop(columns="particle"), fps=50.0)


def test_from_dataframe_single_track_is_noted():
    df = helix_frame(10)
    tr = from_dataframe(df.drop(columns="track_id"), track_id="solo")
    assert tr.track_ids == ["solo"] and [p.kind for p in tr.problems] == ["single_track"]
    assert tr.orientation_kind == "quaternion"


def test_header_unit_conflicting_with_given_units_is_reported(tmp_path):
    df = _lab_table(5)
    pd.DataFrame({"track": df.track_id, "t": df.t, "x [mm]": df.x, "y [mm]": df.y}).to_csv(tmp_path / "c.csv", index=False)
    tr = read_tracks(tmp_path / "c.csv", units="um")
    conflicts = [p for p in tr.problems if p.kind == "unit_conflict"]
    assert {p.column for p in conflicts} == {"x", "y"}
    np.testing.assert_allclose(tr.data["x"], df["x"])           # the given unit wins
    assert read_tracks(tmp_path / "c.csv").data["x"].iloc[0] == pytest.approx(df["x"].iloc[0] * 1e3)
