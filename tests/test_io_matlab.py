"""MATLAB .mat import: variable mapping, head frame vectors, handedness, v7.3 refusal, head-axis flip."""
import numpy as np
import pytest
from scipy.io import savemat

from spermtrack.io import read_tracks
from spermtrack.orientation import track_axes, track_rotations

from _io_helpers import helix_frame


def _frame_vectors(n=30):
    df = helix_frame(n, 50.0)
    m = track_rotations(df).as_matrix()
    return df, m[:, :, 2], m[:, :, 0], m[:, :, 1]     # tangent = xi3, normal = xi1, binormal = xi2


def test_mat_tangent_normal_binormal(tmp_path):
    df, T, N, B = _frame_vectors()
    savemat(tmp_path / "cell.mat", {"time": df["t"].to_numpy(), "headX": df["x"].to_numpy(), "headY": df["y"].to_numpy(),
                                    "headZ": df["z"].to_numpy(), "T": T, "N": N, "B": B})
    tr = read_tracks(tmp_path / "cell.mat", map={"x": "headX", "y": "headY", "z": "headZ", "tangent": "T",
                                                "normal": "N", "binormal": "B"})
    assert tr.meta["source_format"] == "mat" and tr.orientation_kind == "directors"
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], df[["x", "y", "z"]], atol=1e-12)
    rel = track_rotations(tr.data).inv() * track_rotations(df)
    assert rel.magnitude().max() < 1e-9
    assert [p.kind for p in tr.problems] == ["single_track"]


def test_mat_position_matrix_frames_and_track_vector(tmp_path):
    df, T, N, _ = _frame_vectors(20)
    pos = df[["x", "y", "z"]].to_numpy() * 1e3            # nm
    tid = np.repeat([1, 2], 10)
    savemat(tmp_path / "two.mat", {"position": pos.T, "frame": np.arange(20), "track": tid, "e3": T})
    tr = read_tracks(tmp_path / "two.mat", fps=50.0, units="nm")
    assert tr.track_ids == ["1", "2"] and tr.orientation_kind == "e3"
    np.testing.assert_allclose(tr.data[["x", "y", "z"]], df[["x", "y", "z"]], atol=1e-9)
    np.testing.assert_allclose(tr.data["t"], np.arange(20) / 50.0)


def test_mat_left_handed_frame_rejected_and_near_orthonormal_repaired(tmp_path, rng):
    df, T, N, B = _frame_vectors()
    B_bad = B.copy()
    B_bad[5] *= -1                                         # left-handed at row 5
    N_noisy = N + rng.normal(0, 0.005, N.shape)            # slightly off: repaired
    savemat(tmp_path / "h.mat", {"t": df["t"].to_numpy(), "x": df["x"].to_numpy(), "y": df["y"].to_numpy(),
                                 "tangent": T, "normal": N_noisy, "binormal": B_bad})
    tr = read_tracks(tmp_path / "h.mat")
    kinds = {p.kind: p for p in tr.problems}
    assert kinds["left_handed"].rows == "5"
    assert kinds["director_orthonormality"].severity == "warning"
    ax = track_axes(tr.data.drop(index=5))
    assert np.allclose(np.einsum("ij,ij->i", ax["e1"], ax["e3"]), 0, atol=1e-12)
    assert np.isnan(tr.data.loc[5, "e1x"])


def test_mat_head_axis_forward_flip(tmp_path):
    df, T, N, _ = _frame_vectors()
    savemat(tmp_path / "f.mat", {"t": df["t"].to_numpy(), "x": df["x"].to_numpy(), "y": df["y"].to_numpy(),
                                 "tangent": -T, "normal": N})
    tr = read_tracks(tmp_path / "f.mat", head_axis_forward=True)
    assert tr.meta["head_axis_convention"] == "forward_flipped"
    ax = track_axes(tr.data)
    np.testing.assert_allclose(ax["e3"], T, atol=1e-12)     # back to head -> flagellum
    np.testing.assert_allclose(ax["e1"], N, atol=1e-12)     # beat plane kept
    assert np.allclose(np.linalg.det(np.stack([ax["e1"], ax["e2"], ax["e3"]], -1)), 1)


def test_mat_v73_and_missing_variables_are_clear(tmp_path):
    (tmp_path / "new.mat").write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64" + b"\0" * 200)
    with pytest.raises(ValueError, match="v7.3"):
        read_tracks(tmp_path / "new.mat")
    savemat(tmp_path / "none.mat", {"foo": np.arange(3)})
    with pytest.raises(ValueError, match="no positions.*foo"):
        read_tracks(tmp_path / "none.mat")
    savemat(tmp_path / "short.mat", {"x": np.arange(3.0), "y": np.arange(4.0), "t": np.arange(3.0)})
    with pytest.raises(ValueError, match="'y' has 4 values, expected 3"):
        read_tracks(tmp_path / "short.mat")
