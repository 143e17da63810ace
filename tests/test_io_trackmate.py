"""TrackMate spots CSV (1/2/4 header rows, unlinked spots) and XML (edge walking, reversed edges, units)."""
import numpy as np
import pandas as pd
import pytest

from spermtrack.io import detect_format, read_tracks, validate

from _io_helpers import helix_frame, trackmate_csv, trackmate_spots, trackmate_xml

FPS = 20.0


def _truth():
    return pd.concat([helix_frame(25, FPS, "a"), helix_frame(18, FPS, "b", offset=(40, 5, 0))], ignore_index=True)


@pytest.mark.parametrize("header_rows", [1, 2, 3, 4])
def test_spots_csv_header_rows(tmp_path, header_rows):
    truth = _truth()
    spots = trackmate_spots(truth, FPS)
    spots.loc[len(spots)] = ["", 1.0, 2.0, 0.0, 0.5, 10]           # an unlinked spot (empty TRACK_ID)
    path = trackmate_csv(tmp_path / "spots.csv", spots, header_rows=header_rows)
    assert detect_format(path) == "trackmate-csv"
    tr = read_tracks(path)
    assert tr.track_ids == ["0", "1"] and len(tr.data) == len(truth)
    np.testing.assert_allclose(tr.data[["t", "x", "y", "z"]], truth[["t", "x", "y", "z"]], atol=1e-12)
    unlinked = [p for p in tr.problems if p.kind == "unlinked_spot"]
    assert len(unlinked) == 1 and unlinked[0].rows == str(len(truth)) and unlinked[0].n_rows == 1
    assert any(p.kind == "units_assumed" for p in tr.problems) == (header_rows < 4)
    assert tr.meta["source_units"]["header_rows"] == header_rows


def test_spots_csv_pixel_units_and_unsorted(tmp_path):
    truth = _truth()
    spots = trackmate_spots(truth, FPS)
    spots[["POSITION_X", "POSITION_Y", "POSITION_Z"]] /= 0.2
    spots = spots.sample(frac=1.0, random_state=3)                      # TrackMate writes spots unsorted
    path = trackmate_csv(tmp_path / "px.csv", spots, length_unit="pixel")
    with pytest.raises(ValueError, match="pixel size"):
        read_tracks(path)
    tr = read_tracks(path, pixel_size_um=0.2)
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], truth[["x", "y", "z"]], atol=1e-9)
    assert "rows_reordered" in [p.kind for p in tr.problems]


def test_spots_csv_time_in_frames_needs_fps(tmp_path):
    truth = _truth()
    spots = trackmate_spots(truth, FPS)
    path = trackmate_csv(tmp_path / "f.csv", spots, time_unit="frame")
    with pytest.raises(ValueError, match="frame rate"):
        read_tracks(path)
    tr = read_tracks(path, fps=FPS)
    np.testing.assert_allclose(tr.data["t"], truth["t"], atol=1e-12)


def test_spots_csv_duplicate_frame_reported(tmp_path):
    truth = _truth()
    spots = trackmate_spots(truth, FPS)
    spots.loc[3, ["POSITION_T", "FRAME"]] = [spots.loc[2, "POSITION_T"], spots.loc[2, "FRAME"]]
    tr = read_tracks(trackmate_csv(tmp_path / "d.csv", spots))
    assert ("duplicate_time", "0") in {(p.kind, p.track_id) for p in validate(tr)}


def test_spots_csv_missing_position_column(tmp_path):
    (tmp_path / "bad.csv").write_text("LABEL,ID,TRACK_ID,POSITION_X,FRAME\nID0,0,0,1.0,0\n")
    with pytest.raises(ValueError, match="POSITION_Y"):
        read_tracks(tmp_path / "bad.csv")


@pytest.mark.parametrize("reverse_every", [1000, 2, 1])
def test_xml_edges_walked_whatever_their_direction(tmp_path, reverse_every):
    truth = _truth()
    path = trackmate_xml(tmp_path / "m.xml", truth, FPS, reverse_every=reverse_every)
    tr = read_tracks(path)
    assert tr.meta["source_format"] == "trackmate-xml" and len(tr) == 2
    np.testing.assert_allclose(tr.data[["t", "x", "y", "z"]], truth[["t", "x", "y", "z"]], atol=1e-12)
    lonely = [p for p in tr.problems if p.kind == "unlinked_spot"]
    assert len(lonely) == 1 and lonely[0].n_rows == 1


def test_xml_units_and_frame_interval_from_file(tmp_path):
    truth = _truth()
    scaled = truth.assign(x=truth.x / 1000, y=truth.y / 1000, z=truth.z / 1000)
    path = trackmate_xml(tmp_path / "mm.xml", scaled, FPS, spatial="mm", timeunits="frame")
    tr = read_tracks(path)
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], truth[["x", "y", "z"]], atol=1e-9)
    np.testing.assert_allclose(tr.data["t"], truth["t"], atol=1e-12)   # FRAME * timeinterval
    assert tr.fps == pytest.approx(FPS) and tr.meta["source_units"]["length"] == "mm"


def test_xml_filtered_tracks_reported(tmp_path):
    path = trackmate_xml(tmp_path / "f.xml", _truth(), FPS, filtered_out=["b"])
    tr = read_tracks(path)
    assert tr.track_ids == ["0"]
    filt = [p for p in tr.problems if p.kind == "filtered_track"]
    assert len(filt) == 1 and filt[0].track_id == "1" and filt[0].n_rows == 18
    assert len(read_tracks(path, include_filtered=True)) == 2


def test_xml_not_trackmate(tmp_path):
    (tmp_path / "x.xml").write_text("<root/>")
    with pytest.raises(ValueError, match="not a TrackMate"):
        read_tracks(tmp_path / "x.xml")
