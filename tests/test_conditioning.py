"""Conditioning on head tracks: settings, exact gap filling on SO(3) and S^2, splitting, STR <= 1."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.casa import casa_parameters
from spermtrack.conditioning import ConditioningSettings, condition, motility_state
from spermtrack.orientation import E3_COLUMNS, QUAT_COLUMNS, continuous_quaternions

FPS = 100.0


def _spinning(n: int = 200, omega=(0.0, 2.0, 9.0), track_id: str = "a") -> pd.DataFrame:
    """A cell on a cubic path spinning at constant angular velocity (body frame): Slerp and a cubic
    spline are exact on it."""
    t = np.arange(n) / FPS
    rot = Rotation.from_rotvec([0.3, -0.2, 0.5]) * Rotation.from_rotvec(np.outer(t, omega))
    x = 20 * t + 3 * t ** 2 - t ** 3
    return pd.DataFrame({"track_id": track_id, "t": t, "x": x, "y": 5 * t ** 3, "z": 1.0 - 2 * t ** 2,
                         **dict(zip(QUAT_COLUMNS, continuous_quaternions(rot).T))})


def _tracks(df: pd.DataFrame, **meta) -> Tracks:
    return Tracks(df, {"fps": FPS, **meta})


def test_settings_validation():
    assert ConditioningSettings.from_options(max_gap_frames=3.0, jump_threshold=None).max_gap_frames == 3
    assert ConditioningSettings.from_options().jump_threshold == 10.0
    for bad in ({"jump_threshold": float("nan")}, {"jump_threshold": -1}, {"max_gap_frames": -1},
                {"max_gap_frames": 2.5}, {"smooth_hz": float("inf")}, {"smooth_hz": 10, "smooth_beats": 1},
                {"trace_start_tolerance_um": 0}, {"jump_thresold": 3}, {"smooth_hz": "fast"}, {"enabled": "yes"}):
        with pytest.raises(ValueError, match="conditioning"):
            ConditioningSettings.from_options(**bad)
    assert ConditioningSettings(jump_threshold=math.inf).to_dict()["jump_threshold"] == "inf"


def test_quaternion_and_position_gaps_filled_exactly():
    df = _spinning()
    truth = df.copy()
    holes = [20, 21, 22, 80, 150]
    df.loc[holes, ["x", "y", "z"]] = np.nan
    df.loc[[40, 41, 120], QUAT_COLUMNS] = np.nan
    df = df.drop(index=[60, 61])                       # frames missing from the table
    out = condition(_tracks(df))
    assert out.track_ids == ["a"] and len(out.data) == len(truth)
    np.testing.assert_allclose(out.data[["x", "y", "z"]], truth[["x", "y", "z"]], atol=1e-9)
    err = (Tracks.rotations(out.data) * Tracks.rotations(truth).inv()).magnitude()
    assert np.degrees(err).max() < 1e-6
    q = out.data[QUAT_COLUMNS].to_numpy()
    assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0)  # sign continuity kept
    filled = [p for p in out.problems if p.kind == "filled_gap"][0]
    assert filled.rows == "20-22,40-41,60-61,80,120,150" and filled.n_rows == 10


def test_e3_only_axis_filled_on_the_great_circle():
    n = 120
    t = np.arange(n) / FPS
    axis = np.array([1.0, 2.0, 2.0]) / 3              # perpendicular to e3(0): e3 moves on a great circle
    e3 = Rotation.from_rotvec(np.outer(4.0 * t, axis)).apply(np.array([0.0, 1.0, -1.0]) / np.sqrt(2))
    df = pd.DataFrame({"track_id": "e", "t": t, "x": 30 * t, "y": 0 * t, "z": 0 * t, **dict(zip(E3_COLUMNS, e3.T))})
    truth = df.copy()
    df.loc[[30, 31, 32, 33], E3_COLUMNS] = np.nan
    out = condition(_tracks(df))
    np.testing.assert_allclose(out.data[E3_COLUMNS], truth[E3_COLUMNS], atol=1e-12)


def test_jump_frames_rejected_persistent_shift_splits():
    df = _spinning(300)
    truth = df.copy()
    df.loc[[50, 51, 52], "x"] += 18.0                   # an excursion that comes back
    df.loc[120, ["y", "z"]] -= 16.0
    df.loc[200:, "x"] += 25.0                           # the tracker moved to another object
    out = condition(_tracks(df))
    assert out.track_ids == ["a/1", "a/2"]
    kinds = {p.kind: p.rows for p in out.problems}
    assert kinds["jump_frame"] == "50-52,120" and kinds["split_at_jump"] == "200"
    first = out.track("a/1")
    np.testing.assert_allclose(first[["x", "y", "z"]], truth.loc[:199, ["x", "y", "z"]], atol=1e-6)
    rec = out.meta["conditioning"]["tracks"]["a"]
    assert [s["frames"] for s in rec["segments"]] == ["0-199", "200-299"]


def test_edges_trimmed_short_segments_dropped_and_reported():
    df = _spinning(100)
    df.loc[:2, "x"] = np.nan
    df.loc[40:49, "x"] = np.nan                        # long gap -> split
    df.loc[51:60, "x"] = np.nan                        # frame 50 alone between two long gaps
    out = condition(_tracks(df), {"max_gap_frames": 4})
    kinds = {p.kind: p for p in out.problems}
    assert kinds["trimmed_edge"].rows == "0-2"
    assert kinds["short_segment"].rows == "50" and kinds["short_segment"].severity == "error"
    assert out.track_ids == ["a/1", "a/2"]
    assert out.track("a/1")["t"].iloc[0] == pytest.approx(0.03)


def test_disabled_and_clean_tracks_unchanged():
    tr = _tracks(pd.concat([_spinning(track_id="a"), _spinning(track_id="b")]))
    off = condition(tr, ConditioningSettings(enabled=False))
    pd.testing.assert_frame_equal(off.data, tr.data)
    assert off.meta["conditioning"] == {"enabled": False}
    on = condition(tr)
    pd.testing.assert_frame_equal(on.data, tr.data)
    assert on.problems == [] and set(on.meta["conditioning"]["segments"]) == {"a", "b"}


def test_smoothing_cutoff_removes_noise_and_needs_a_beat_for_beats():
    df = _spinning(400)
    rng = np.random.default_rng(0)
    noisy = df.copy()
    noisy[["x", "y", "z"]] += rng.normal(0, 0.3, (len(df), 3))
    out = condition(_tracks(noisy), {"smooth_hz": 5.0})
    err_in = np.abs(noisy[["x", "y", "z"]].to_numpy() - df[["x", "y", "z"]].to_numpy())[20:-20].std()
    err_out = np.abs(out.data[["x", "y", "z"]].to_numpy() - df[["x", "y", "z"]].to_numpy())[20:-20].std()
    assert err_out < 0.4 * err_in
    same = condition(_tracks(noisy, beat_frequency_hz=10.0), {"smooth_beats": 2.0})  # 10 Hz / 2 = 5 Hz
    np.testing.assert_allclose(same.data[["x", "y", "z"]], out.data[["x", "y", "z"]])
    with pytest.raises(ValueError, match="beat frequency"):
        condition(_tracks(noisy), {"smooth_beats": 1.0})
    with pytest.raises(ValueError, match="Nyquist"):
        condition(_tracks(noisy), {"smooth_hz": 60.0})


def test_motility_of_head_only_tracks():
    t = np.arange(300) / FPS
    still = pd.DataFrame({"track_id": "still", "t": t, "x": 5.0 + 0.05 * np.sin(t), "y": 3.0 + 0 * t, "z": 10 * t})
    drift = still.assign(track_id="drift", x=still["x"] + 12 * t)
    swim = pd.DataFrame({"track_id": "swim", "t": t, "x": 40 * t, "y": 2 * np.sin(2 * np.pi * 15 * t), "z": 0 * t})
    st_ = motility_state(_tracks(pd.concat([still, drift, swim]))).set_index("track_id")
    assert st_.loc["still", "motility"] == "immotile" and st_.loc["drift", "motility"] == "drifting"
    assert st_.loc["swim", "motility"] == "motile"
    assert st_.loc["still", "axial_um_s"] == pytest.approx(10.0, rel=0.05)
    dimless = Tracks(swim, {"fps": FPS, "units": {"length": "L", "time": "beat"}})
    assert motility_state(dimless)["motility"].tolist() == ["unknown"]


@settings(max_examples=200, deadline=None)
@given(n=st.integers(5, 150), w=st.integers(1, 40), amp=st.floats(0, 10), noise=st.floats(0, 3),
       speed=st.floats(0, 100), freq=st.floats(1, 40), seed=st.integers(0, 2 ** 16))
def test_str_never_exceeds_one(n, w, amp, noise, speed, freq, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    p = np.column_stack([speed * t + amp * np.sin(2 * np.pi * freq * t), rng.normal(0, noise + 1e-9, n),
                         rng.normal(0, noise + 1e-9, n)])
    try:
        out = casa_parameters(p, FPS, w / FPS)
    except ValueError:
        return
    assert not out["STR"] > 1.0
    assert not out["LIN"] > 1.0 + 1e-12


def test_2d_track_with_extra_columns():
    t = np.arange(100) / FPS
    df = pd.DataFrame({"track_id": "p", "t": t, "x": 30 * t, "y": np.sin(9 * t), "frame": np.arange(100),
                       "label": "L"})
    df.loc[[10, 11], "x"] = np.nan
    df = df.drop(index=[30])
    df.loc[60, "y"] += 25.0
    out = condition(_tracks(df))
    assert len(out.data) == 100 and "z" not in out.data.columns
    assert out.data["frame"].tolist() == list(range(100)) and (out.data["label"] == "L").all()
    np.testing.assert_allclose(out.data["x"], 30 * t, atol=1e-9)
    assert {p.kind: p.rows for p in out.problems} == {"jump_frame": "60", "filled_gap": "10-11,30,60"}


def test_slow_small_amplitude_swimmers_are_not_called_immotile():
    """The bundled kappa-model cells wiggle < 0.5 um at 50 fps but their heads spin: motile, graded."""
    from pathlib import Path

    from spermtrack.conditioning import motility_state
    from spermtrack.io import read_tracks

    tracks = read_tracks(Path(__file__).parents[1] / "examples" / "example_tracks.csv")
    states = motility_state(tracks).set_index("track_id")
    assert (states["motility"] == "motile").all(), states[["motility", "reason"]]
    # the same heads held still (orientation of the first frame kept): no beat, no spin -> immotile
    still = tracks.data.copy()
    for c in ["qw", "qx", "qy", "qz"]:
        still[c] = still.groupby("track_id")[c].transform("first")
    g = still.groupby("track_id")
    for c in ["x", "y", "z"]:
        still[c] = g[c].transform("first") + 0.01 * (still["t"] - g["t"].transform("first"))
    states = motility_state(Tracks(still, tracks.meta)).set_index("track_id")
    assert (states["motility"] == "immotile").all(), states[["motility", "reason"]]
