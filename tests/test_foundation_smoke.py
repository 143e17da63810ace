import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from spermtrack import Tracks
from spermtrack.cli import app
from spermtrack.io import read_tracks, validate, write_tracks
from spermtrack.orientation import continuous_quaternions, track_rotations


def _helix(n=200):
    t = np.arange(n) / 50.0
    rot = Rotation.from_rotvec(np.outer(t, [0, 0, 2.0]))
    return pd.DataFrame({"track_id": "a", "t": t, "x": np.cos(t), "y": np.sin(t), "z": 3 * t,
                         **dict(zip(["qw", "qx", "qy", "qz"], continuous_quaternions(rot).T))})


def test_canonical_round_trip(tmp_path):
    tr = Tracks(_helix(), {"fps": 50.0})
    for name in ["a.csv", "a.parquet"]:
        write_tracks(tr, tmp_path / name)
        back = read_tracks(tmp_path / name)
        pd.testing.assert_frame_equal(back.data[tr.data.columns], tr.data, check_exact=True)
        assert back.fps == 50.0


def test_rotations_from_quaternion_columns():
    df = _helix()
    rot = track_rotations(df)
    small = df["t"] * 2.0 < np.pi
    assert np.allclose(rot.as_rotvec()[small, 2], df["t"][small] * 2.0)


def test_validate_flags_non_increasing_time():
    df = _helix(10)
    df.loc[5, "t"] = df.loc[4, "t"]
    problems = validate(Tracks(df))
    assert [p.kind for p in problems] == ["non_increasing_time"]


def test_cli_validate_exit_codes(tmp_path):
    path = write_tracks(Tracks(_helix()), tmp_path / "ok.csv")
    runner = CliRunner()
    assert runner.invoke(app, ["validate", str(path)]).exit_code == 0
    assert runner.invoke(app, ["validate", str(tmp_path / "missing.csv")]).exit_code == 2
