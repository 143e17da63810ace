"""SpermQ-MF 3-file exports: parsing quirks and the head track / body frame derived from a known waveform."""
import numpy as np
import pytest

from spermtrack.io import detect_format, read_tracks, write_tracks
from spermtrack.orientation import track_axes

from _io_helpers import spermq_truth, write_spermq

FPS = 500.0


def _angles_deg(a, b, signed=True):
    d = np.einsum("ij,ij->i", a, b)
    return np.degrees(np.arccos(np.clip(d if signed else np.abs(d), -1, 1)))


def _read(tmp_path, shift=0.0, **kw):
    frames, arc, lab, head, R = spermq_truth(shift=shift)
    path = write_spermq(tmp_path, "cell", frames, arc, lab, empty=[(3, 70), (4, 0), (9, 2)])
    return read_tracks(path, fps=FPS, **kw), head, R


def test_layout_quirks_decimal_comma_latin1_footer_empty_cells(tmp_path):
    tr, head, R = _read(tmp_path)
    assert detect_format(tmp_path / "cell_coordY.txt") == "spermq-mf"
    assert tr.meta["source_format"] == "spermq-mf" and tr.track_ids == ["cell"]
    kinds = [(p.kind, p.rows) for p in tr.problems]
    assert ("missing_value", "4") in kinds                  # frame 4 lost its head point: reported, not silent
    assert sum(k == "footer" for k, _ in kinds) == 3
    assert len(tr.data) == 199
    cl = tr.centreline
    assert set(cl.columns) == {"track_id", "t", "s", "x", "y", "z"}
    assert len(cl) == 200 * 81 - 3                          # three empty cells are missing points


def test_head_position_and_frame_match_the_waveform(tmp_path):
    tr, head, R = _read(tmp_path, beat_frequency_hz=25.0)
    rows = np.rint(tr.data["t"].to_numpy() * FPS).astype(int)
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], head[rows], atol=1e-5)   # 6 decimals in the file
    ax, m = track_axes(tr.data), R.as_matrix()[rows]
    # xi3: linear fit over the default 2.5-10 um of a flagellum curving as amp*s^2: the LS slope of
    # amp*s^2*cos(ks - wt) there is amp*(2*6.25 +- ...) -> bias up to ~0.08 rad = 4.7 deg (the window
    # moved from 0-5 um, where z is worst on real traces: the bias is the price, tested with 0-5 um below)
    assert _angles_deg(ax["e3"], m[:, :, 2]).max() < 5.0
    near, _, _ = _read(tmp_path, beat_frequency_hz=25.0, axis_window_um=(0.0, 5.0))
    assert _angles_deg(track_axes(near.data)["e3"], m[:, :, 2]).max() < 2.5   # amp*5 rad = 1.7 deg
    e1_err = _angles_deg(ax["e1"], m[:, :, 0], signed=False)
    assert np.median(e1_err) < 5.0 and e1_err.max() < 6.0
    assert tr.meta["spermq"]["beat_frequency_source"] == "given" and tr.meta["beat_frequency_hz"] == 25.0


def test_xi1_sign_follows_the_asymmetric_side(tmp_path):
    tr, _, R = _read(tmp_path, shift=0.3)
    rows = np.rint(tr.data["t"].to_numpy() * FPS).astype(int)
    e1 = track_axes(tr.data)["e1"]
    assert (np.einsum("ij,ij->i", e1, R.as_matrix()[rows][:, :, 0]) > 0.99).all()


def test_beat_frequency_measured_in_the_body_frame(tmp_path):
    tr, _, _ = _read(tmp_path)
    # body frame: the 2 Hz roll does not shift the line; 200 frames resolve 2.5 Hz, the peak is refined
    assert abs(tr.meta["beat_frequency_hz"] - 25.0) < 0.25
    assert tr.meta["spermq"]["beat_frequency_source"] == "measured (body frame)"
    assert tr.meta["spermq"]["beat_status"] == "ok"
    assert abs(tr.meta["spermq"]["roll_hz"] - 2.0) < 0.1


def test_head_offset_and_smoothing_options(tmp_path):
    base, head, R = _read(tmp_path, beat_frequency_hz=25.0)
    off, _, _ = _read(tmp_path, beat_frequency_hz=25.0, head_offset_um=2.0)
    e3 = track_axes(base.data)["e3"]
    np.testing.assert_allclose(off.data[["x", "y", "z"]].to_numpy(), base.data[["x", "y", "z"]].to_numpy() - 2.0 * e3,
                               atol=1e-9)
    sm, _, _ = _read(tmp_path, beat_frequency_hz=25.0, smooth_frames=7)
    # the truth is a straight line at constant speed: order-2 smoothing leaves it (to rounding)
    rows = np.rint(sm.data["t"].to_numpy() * FPS).astype(int)
    np.testing.assert_allclose(sm.data[["x", "y", "z"]], head[rows], atol=1e-5)
    assert sm.meta["spermq"]["smooth_frames"] == 7


def test_convert_keeps_centreline(tmp_path):
    tr, _, _ = _read(tmp_path)
    write_tracks(tr, tmp_path / "out.parquet")
    back = read_tracks(tmp_path / "out.parquet")
    assert back.meta["source_format"] == "spermq-mf" and len(back.centreline) == len(tr.centreline)


def test_errors_missing_file_no_fps_mismatched_frames(tmp_path):
    frames, arc, lab, _, _ = spermq_truth(n_frames=20)
    path = write_spermq(tmp_path, "c", frames, arc, lab, decimal=".", footer=False, encoding="utf-8")
    with pytest.raises(ValueError, match="frame rate"):
        read_tracks(path)
    assert len(read_tracks(path, fps=FPS).data) == 20      # decimal points, no footer
    (tmp_path / "c_coordZ.txt").unlink()
    with pytest.raises(ValueError, match="c_coordZ.txt"):
        read_tracks(path, fps=FPS)
    write_spermq(tmp_path, "d", frames[:-1], arc, lab[:-1])
    (tmp_path / "d_coordX.txt").write_bytes((tmp_path / "c_coordX.txt").read_bytes())
    with pytest.raises(ValueError, match="frame indices differ"):
        read_tracks(tmp_path / "d_coordX.txt", fps=FPS)
