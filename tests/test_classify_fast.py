"""The fast route of the path-mode features gives the same numbers as straightforward references.

* :func:`local_loops` (bounding-box pre-filter) vs. testing every segment pair in a plain loop;
* :func:`head_roll_deg_per_beat` (vectorised rotation products) vs. ``scipy`` ``Slerp``, and its
  analytic value for a uniform spin;
* :func:`path_features` on whole-table arrays (optionally in worker processes) vs. the per-track
  pandas route (:func:`_rows_features`), for quaternion, director and position-only tracks and
  tracks with missing rows.
"""
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation, Slerp

from spermtrack import Tracks
from spermtrack.classify import FEATURE_COLUMNS, classify, path_features
from spermtrack.classify._loops import local_loops
from spermtrack.classify.features import _rows_features, head_roll_deg_per_beat
from spermtrack.classify.synthetic import MODE_EXAMPLES, screw_track
from spermtrack.orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS

META = {"beat_frequency_hz": 10.0, "units": {"length": "um", "time": "s"}}


def loops_reference(xy, max_gap, min_area, min_radius):
    """Every pair ``(i, j)``, ``2 <= j - i <= max_gap``, tested one by one (same formulas)."""
    rho = np.hypot(xy[:, 0], xy[:, 1])
    n_seg = len(xy) - 1
    found = []
    for k in range(2, min(max_gap, n_seg - 1) + 1):
        for i in range(n_seg - k):
            j = i + k
            a_i, d_i, a_j, d_j = xy[i], xy[i + 1] - xy[i], xy[j], xy[j + 1] - xy[j]
            denom = d_i[0] * d_j[1] - d_i[1] * d_j[0]
            if not abs(denom) > 1e-300:
                continue
            r = a_j - a_i
            s_i = (r[0] * d_j[1] - r[1] * d_j[0]) / denom
            s_j = (r[0] * d_i[1] - r[1] * d_i[0]) / denom
            if not (0 <= s_i < 1 and 0 <= s_j < 1):
                continue
            poly = np.vstack([a_i + s_i * d_i, xy[i + 1:j + 1]])
            x, y = poly[:, 0], poly[:, 1]
            area = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
            if area >= min_area and rho[i + 1:j + 1].min() > min_radius:
                found.append((i, j))
    return np.array(found, int).reshape(-1, 2)


def _loopy_path(n=400, seed=0):
    """Circle of radius 3 with a loop of radius 1 per 24 samples, plus noise: many loops."""
    rng = np.random.default_rng(seed)
    tau = np.arange(n) / 24
    c = 3 * np.column_stack([np.cos(0.4 * tau), np.sin(0.4 * tau)])
    return c + np.column_stack([np.cos(2 * np.pi * tau), np.sin(2 * np.pi * tau)]) + rng.normal(0, 0.05, (n, 2))


@pytest.mark.parametrize("seed", [0, 1])
def test_local_loops_match_pairwise_reference(seed):
    xy = _loopy_path(seed=seed)
    for min_area, min_radius in [(0.1, 0.5), (1.0, 2.5), (0.0, 0.0)]:
        fast = local_loops(xy, max_gap=36, min_area=min_area, min_radius=min_radius)
        ref = loops_reference(xy, 36, min_area, min_radius)
        np.testing.assert_array_equal(fast, ref)
    assert len(local_loops(xy, 36, 0.1, 0.5)) >= 10  # one loop per beat is there to be found


def test_local_loops_smallest_loop_exact():
    # segment 0 (0,0)->(2,0) is crossed by segment 2 (2,1)->(1,-1) at (1.5, 0): the loop
    # (1.5,0), (2,0), (2,1) has area 1/4; shifted 10 from the axis
    xy = np.array([[0, 0], [2, 0], [2, 1], [1, -1], [1, -3]], float) + 10.0
    np.testing.assert_array_equal(local_loops(xy, 36, 0.24, 5.0), [[0, 2]])
    assert len(local_loops(xy, 36, 0.26, 5.0)) == 0  # area below the threshold
    assert len(local_loops(xy, 36, 0.24, 15.7)) == 0  # vertex (12, 10) nearer the axis
    assert len(local_loops(xy, 1, 0.0, 0.0)) == 0  # gap too short to close


def test_local_loops_star():
    # a star: strokes through the centre along a slowly turning line; its petals close near the
    # centre, so they count only for a small min_radius
    tau = np.arange(300) / 24
    star = 2 * np.cos(2 * np.pi * tau)[:, None] * np.column_stack([np.cos(0.3 * tau), np.sin(0.3 * tau)])
    np.testing.assert_array_equal(local_loops(star, 36, 0.01, 0.3), loops_reference(star, 36, 0.01, 0.3))
    assert len(local_loops(star, 36, 0.01, 0.3)) > 0
    assert len(local_loops(star, 36, 0.01, 1.0)) == 0


def _slerp_head_roll(tau, rotations):
    slerp = Slerp(tau, rotations)
    tt = tau[tau <= tau[-1] - 1.0]
    return float(np.rad2deg((slerp(tt + 1.0) * slerp(tt).inv()).mean().magnitude()))


def test_head_roll_matches_slerp_and_uniform_spin():
    rng = np.random.default_rng(2)
    tau = np.cumsum(rng.uniform(0.05, 0.15, 600))  # uneven sampling: interpolation matters
    rot = Rotation.from_rotvec(np.outer(tau, [0.2, -0.4, 1.1])) * Rotation.from_rotvec(rng.normal(0, 0.1, (600, 3)))
    assert head_roll_deg_per_beat(tau, rot) == pytest.approx(_slerp_head_roll(tau, rot), rel=1e-12)
    # uniform spin of 20 deg per beat about a fixed axis, seen in the lab frame
    spin = Rotation.from_rotvec(np.outer(np.deg2rad(20.0) * tau, [0.6, 0.0, 0.8])) * Rotation.from_euler(
        "xyz", [10, 70, -30], degrees=True)
    assert head_roll_deg_per_beat(tau, spin) == pytest.approx(20.0, rel=1e-10)
    assert np.isnan(head_roll_deg_per_beat(np.array([0.0, 0.5, 0.9]), Rotation.identity(3)))


def _mixed_table():
    """Quaternion, director and position-only tracks, and tracks with missing rows."""
    frames = []
    for k, mode in enumerate(["HL", "TR", "SS", "HR", "CR", "SR"]):
        f = screw_track(**MODE_EXAMPLES[mode], beats=12, noise_um=0.2, seed=k, track_id=f"t{k}_{mode}",
                        rotation=Rotation.random(random_state=k))
        if k == 1:  # directors instead of quaternions
            m = Rotation.from_quat(f[QUAT_COLUMNS].to_numpy(), scalar_first=True).as_matrix()
            f = f.drop(columns=QUAT_COLUMNS)
            f[E3_COLUMNS], f[E1_COLUMNS] = m[:, :, 2], m[:, :, 0]
        if k == 2:  # positions only
            f = f.drop(columns=QUAT_COLUMNS)
        if k == 3:  # a missing position: the per-row route leaves it out
            f.loc[f.index[40], "x"] = np.nan
        if k == 4:  # orientation missing on some rows only
            f.loc[f.index[10:20], QUAT_COLUMNS] = np.nan
        frames.append(f)
    return Tracks(pd.concat(frames, ignore_index=True), dict(META))


def _reference_features(tracks):
    rows = [{"track_id": tid, **_rows_features(g, tracks.beat_frequency)} for tid, g in tracks]
    return pd.DataFrame(rows).reindex(columns=FEATURE_COLUMNS)


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_path_features_match_per_track_route(n_jobs):
    tracks = _mixed_table()
    fast = path_features(tracks, n_jobs=n_jobs)
    ref = _reference_features(tracks)
    pd.testing.assert_frame_equal(fast.reset_index(drop=True), ref, check_exact=False, rtol=1e-12, atol=0.0)
    assert fast["feature_status"].str.startswith("ok").sum() >= 5
    assert "1 rows with missing t/x/y/z left out" in fast.set_index("track_id").loc["t3_HR", "feature_status"]
    assert np.isfinite(fast.set_index("track_id").loc["t1_TR", "head_roll_deg_per_beat"])  # from directors
    assert np.isnan(fast.set_index("track_id").loc["t2_SS", "head_roll_deg_per_beat"])


def test_classify_same_in_worker_processes():
    tracks = _mixed_table()
    one, two = classify(tracks, n_jobs=1), classify(tracks, n_jobs=2)
    pd.testing.assert_frame_equal(one, two)
    assert list(one["track_id"]) == sorted(tracks.data["track_id"].unique())
