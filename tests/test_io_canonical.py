"""Canonical CSV/Parquet: lossless round trips, sidecar, centreline, repairs, rigid-motion property."""
import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st, HealthCheck
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.io import read_tracks, validate, write_tracks
from spermtrack.orientation import QUAT_COLUMNS, track_rotations

from _io_helpers import helix_tracks


@pytest.mark.parametrize("first,second", [("a.csv", "b.parquet"), ("a.parquet", "b.csv")])
def test_round_trip_csv_parquet_is_lossless(tmp_path, first, second):
    tr = helix_tracks()
    write_tracks(tr, tmp_path / first)
    mid = read_tracks(tmp_path / first)
    write_tracks(mid, tmp_path / second)
    back = read_tracks(tmp_path / second)
    pd.testing.assert_frame_equal(back.data, tr.data, check_exact=True)
    assert back.meta["fps"] == 50.0 and back.meta["species"] == "synthetic"
    assert back.problems == []


def test_sidecar_written_and_schema_checked(tmp_path):
    path = write_tracks(helix_tracks(1), tmp_path / "t.csv")
    side = json.loads((tmp_path / "t.csv.meta.json").read_text())
    assert side["fps"] == 50.0 and side["units"] == {"length": "um", "time": "s"}
    side["fps"] = -3
    (tmp_path / "t.csv.meta.json").write_text(json.dumps(side))
    kinds = [p.kind for p in validate(path)]
    assert "sidecar_schema" in kinds


def test_centreline_round_trip(tmp_path):
    tr = helix_tracks(1, n=5)
    tr.centreline = pd.DataFrame({"track_id": "cell0", "t": np.repeat(tr.data["t"], 3).to_numpy(),
                                  "s": np.tile([0.0, 1.0, 2.0], 5), "x": np.arange(15.0), "y": 0.0, "z": 1.0})
    write_tracks(tr, tmp_path / "c.parquet")
    back = read_tracks(tmp_path / "c.parquet")
    pd.testing.assert_frame_equal(back.centreline, tr.centreline)
    assert back.meta["centreline_file"] == "c.parquet.centreline.parquet"


def test_quaternion_sign_flip_is_repaired_and_reported(tmp_path):
    tr = helix_tracks(1)
    df = tr.data.copy()
    df.loc[40:60, QUAT_COLUMNS] *= -1
    write_tracks(Tracks(df, tr.meta), tmp_path / "f.csv")
    flagged = validate(tmp_path / "f.csv")
    assert [p.kind for p in flagged] == ["quaternion_sign"] and flagged[0].rows == "40,61"
    back = read_tracks(tmp_path / "f.csv")
    np.testing.assert_allclose(back.data[QUAT_COLUMNS], tr.data[QUAT_COLUMNS], atol=1e-15)
    sign = [p for p in back.problems if p.kind == "quaternion_sign"]
    assert sign and sign[0].n_rows == 21


def test_non_unit_quaternions_normalised_with_warning_or_rejected(tmp_path):
    df = helix_tracks(1).data.copy()
    df.loc[3, QUAT_COLUMNS] *= 1.05   # warn + normalise
    df.loc[7, QUAT_COLUMNS] *= 1.5    # unusable
    write_tracks(Tracks(df), tmp_path / "q.csv")
    back = read_tracks(tmp_path / "q.csv")
    norms = np.linalg.norm(back.data[QUAT_COLUMNS].to_numpy(), axis=1)
    assert np.allclose(norms[np.isfinite(norms)], 1) and np.isnan(norms[7])
    got = {(p.severity, p.rows) for p in back.problems if p.kind == "quaternion_norm"}
    assert got == {("warning", "3"), ("error", "7")}
    found = {(p.severity, p.rows) for p in validate(tmp_path / "q.csv") if p.kind == "quaternion_norm"}
    assert found == {("warning", "3"), ("error", "7")}


def test_unsorted_rows_sorted_and_noted(tmp_path):
    df = helix_tracks(2).data.sample(frac=1.0, random_state=1)
    df.to_csv(tmp_path / "u.csv", index=False, float_format="%.17g")
    kinds = {p.kind for p in validate(tmp_path / "u.csv")}
    assert "non_increasing_time" in kinds          # the file itself is out of order
    back = read_tracks(tmp_path / "u.csv")
    assert [p.kind for p in back.problems] == ["rows_reordered"]
    pd.testing.assert_frame_equal(back.data, helix_tracks(2).data, check_exact=True)


def test_empty_and_non_numeric_cells_reported_not_silently_dropped(tmp_path):
    path = tmp_path / "bad.csv"
    write_tracks(helix_tracks(1, n=10), path)
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[2] = ""                 # empty x in data row 2
    lines[3] = ",".join(cells)
    cells = lines[6].split(",")
    cells[3] = "abc"              # non-numeric y in data row 5
    lines[6] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    back = read_tracks(path)
    assert len(back.data) == 8
    found = {(p.kind, p.column, p.rows) for p in back.problems}
    assert found == {("missing_value", "x", "2"), ("not_a_number", "y", "5"), ("missing_value", "y", "5")}
    assert {(p.kind, p.rows) for p in validate(path)} >= {("missing_value", "2"), ("not_a_number", "5")}


def test_missing_required_column_is_an_error(tmp_path):
    helix_tracks(1).data.drop(columns=["y"]).to_csv(tmp_path / "m.csv", index=False)
    assert read_tracks.__name__  # the canonical reader refuses it with a clear message:
    with pytest.raises(ValueError, match="'y'"):
        read_tracks(tmp_path / "m.csv", format="canonical")


def _rigid(df: pd.DataFrame, rot: Rotation, shift: np.ndarray) -> pd.DataFrame:
    out = df.copy()
    out[["x", "y", "z"]] = rot.apply(df[["x", "y", "z"]].to_numpy(copy=True)) + shift
    out[QUAT_COLUMNS] = (rot * track_rotations(df)).as_quat(scalar_first=True)
    return out


def _export_import(tr: Tracks, path) -> Tracks:
    """Canonical CSV/Parquet, or a lab-style CSV in mm with its own column names."""
    if path.suffix != ".mm":
        return read_tracks(write_tracks(tr, path))
    d = tr.data
    lab = pd.DataFrame({"Cell": d.track_id, "Time": d.t, "PosX": d.x / 1e3, "PosY": d.y / 1e3, "PosZ": d.z / 1e3,
                        **{c: d[c] for c in QUAT_COLUMNS}})
    lab.to_csv(path.with_suffix(".csv"), index=False, float_format="%.17g")
    return read_tracks(path.with_suffix(".csv"), units="mm",
                       map={"track_id": "Cell", "t": "Time", "x": "PosX", "y": "PosY", "z": "PosZ"})


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rotvec=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       shift=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
       suffix=st.sampled_from([".csv", ".parquet", ".mm"]))
def test_rigid_motion_commutes_with_import_export(tmp_path, rotvec, shift, suffix):
    """import(export(move(T))) == move(import(export(T))), positions and rotations alike."""
    rot, shift = Rotation.from_rotvec(rotvec), np.asarray(shift)
    tr = helix_tracks(1, n=30)
    a = _export_import(Tracks(_rigid(tr.data, rot, shift), tr.meta), tmp_path / f"moved{suffix}")
    b0 = _export_import(tr, tmp_path / f"plain{suffix}")
    b = Tracks(_rigid(b0.data, rot, shift), b0.meta)
    np.testing.assert_allclose(a.data[["x", "y", "z"]], b.data[["x", "y", "z"]], atol=1e-9)
    ra, rb = track_rotations(a.data), track_rotations(b.data)
    assert np.max((ra.inv() * rb).magnitude()) < 1e-9
    # sign continuity survives the move (no spurious flips)
    q = a.data[QUAT_COLUMNS].to_numpy()
    assert (np.einsum("ij,ij->i", q[1:], q[:-1]) > 0).all()


def test_sidecar_is_strict_json_with_infinite_values(tmp_path):
    import json

    import numpy as np
    import pandas as pd

    from spermtrack import Tracks
    from spermtrack.io import write_tracks

    df = pd.DataFrame({"track_id": "a", "t": [0.0, 1.0], "x": [0.0, 1.0], "y": [0.0, 0.0]})
    meta = {"simulation": {"exact": {"dT_rot_beats": np.inf, "pitch": float("nan"), "rotates": False}}}
    write_tracks(Tracks(df, meta), tmp_path / "a.csv")
    text = (tmp_path / "a.csv.meta.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text)["simulation"]["exact"] == {"dT_rot_beats": None, "pitch": None, "rotates": False}


def test_grouped_sign_continuity_equals_per_track(rng):
    """continuous_quaternions(groups=...) makes each track continuous on its own, never across tracks."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from spermtrack.orientation import continuous_quaternions

    sizes = [1, 5, 40, 2, 17]
    rots = [Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.3, (n, 3)), axis=0)) for n in sizes]
    qs = [r.as_quat(scalar_first=True) * rng.choice([-1.0, 1.0], (len(r), 1)) for r in rots]  # random signs
    groups = np.repeat(np.arange(len(sizes)), sizes)
    together = continuous_quaternions(Rotation.from_quat(np.vstack(qs), scalar_first=True), groups=groups)
    apart = np.vstack([continuous_quaternions(Rotation.from_quat(q, scalar_first=True)) for q in qs])
    np.testing.assert_allclose(together, apart, rtol=0, atol=1e-14)
    starts = np.cumsum([0] + sizes[:-1])
    np.testing.assert_allclose(together[starts], np.vstack(qs)[starts], rtol=0, atol=1e-14)  # first samples keep their sign
    for g in range(len(sizes)):
        q = together[groups == g]
        assert (np.einsum("ij,ij->i", q[1:], q[:-1]) >= 0).all()
