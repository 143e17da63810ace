"""Orientation repair and the head-axis flip (all via Rotation)."""
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.io import from_dataframe, read_tracks, write_tracks
from spermtrack.io.repair import flip_head_axis, polar_rotation, repair_directors
from spermtrack.orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, track_axes, track_rotations

from _io_helpers import helix_frame


def _director_frame(n=20, seed=0):
    rot = Rotation.random(n, random_state=seed)
    m = rot.as_matrix()
    df = pd.DataFrame({"track_id": "a", "t": np.arange(n) * 0.1, "x": 0.0, "y": 0.0, "z": 0.0})
    df[E3_COLUMNS], df[E1_COLUMNS] = m[:, :, 2], m[:, :, 0]
    return df, rot


def test_polar_repair_is_the_nearest_rotation(rng):
    rot = Rotation.random(50, random_state=1)
    noisy = rot.as_matrix() + rng.normal(0, 0.01, (50, 3, 3))
    fixed, det = polar_rotation(noisy)
    assert (det > 0).all()
    assert np.allclose(np.einsum("nij,nkj->nik", fixed, fixed), np.eye(3), atol=1e-12)
    assert (Rotation.from_matrix(fixed) * rot.inv()).magnitude().max() < 0.05


def test_directors_close_repaired_far_rejected(rng):
    df, rot = _director_frame()
    df.loc[2, E1_COLUMNS] = df.loc[2, E1_COLUMNS].to_numpy() + 0.02 * df.loc[2, E3_COLUMNS].to_numpy()  # tilt ~1 deg
    df.loc[3, E1_COLUMNS] = df.loc[3, E3_COLUMNS].to_numpy() * 0.5 + df.loc[3, E1_COLUMNS].to_numpy()   # |e1.e3| = 0.5
    problems = []
    out = repair_directors(df, problems)
    sev = {(p.severity, p.rows) for p in problems if p.kind == "director_orthonormality"}
    assert sev == {("warning", "2"), ("error", "3")}
    ax = track_axes(out.drop(index=3))
    assert np.allclose(np.einsum("ij,ij->i", ax["e1"], ax["e3"]), 0, atol=1e-12)
    assert np.isnan(out.loc[3, E1_COLUMNS].to_numpy(float)).all()
    untouched = out.drop(index=[2, 3])
    np.testing.assert_array_equal(untouched[E3_COLUMNS], df.drop(index=[2, 3])[E3_COLUMNS])


def test_e3_only_normalised():
    df, _ = _director_frame(5)
    df = df.drop(columns=E1_COLUMNS)
    df.loc[1, E3_COLUMNS] = df.loc[1, E3_COLUMNS].to_numpy() * 1.04
    tr = from_dataframe(df)
    assert tr.orientation_kind == "e3"
    assert np.allclose(np.linalg.norm(tr.data[E3_COLUMNS].to_numpy(), axis=1), 1)
    assert [(p.kind, p.severity, p.rows) for p in tr.problems] == [("director_norm", "warning", "1")]


@pytest.mark.parametrize("kind", ["quaternion", "directors", "e3"])
def test_head_axis_flip_reverses_xi3_keeps_xi1_and_handedness(kind):
    df, rot = _director_frame()
    if kind == "quaternion":
        df = df.drop(columns=E3_COLUMNS + E1_COLUMNS)
        df[QUAT_COLUMNS] = rot.as_quat(scalar_first=True)
    elif kind == "e3":
        df = df.drop(columns=E1_COLUMNS)
    before = track_axes(df)
    after = track_axes(flip_head_axis(df))
    np.testing.assert_allclose(after["e3"], -before["e3"], atol=1e-12)
    if kind != "e3":
        np.testing.assert_allclose(after["e1"], before["e1"], atol=1e-12)
        np.testing.assert_allclose(after["e2"], -before["e2"], atol=1e-12)
        assert np.allclose(np.linalg.det(track_rotations(flip_head_axis(df)).as_matrix()), 1)


def test_head_axis_forward_recorded_in_sidecar(tmp_path):
    df = helix_frame(10)
    write_tracks(Tracks(df), tmp_path / "a.csv")
    tr = read_tracks(tmp_path / "a.csv", head_axis_forward=True)
    assert tr.meta["head_axis_convention"] == "forward_flipped"
    e3 = track_axes(tr.data)["e3"]
    np.testing.assert_allclose(e3, -track_axes(df)["e3"], atol=1e-12)
