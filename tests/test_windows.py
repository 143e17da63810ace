"""Time-resolved windows: each window's own beat frequency, and where psi can (not) be resolved."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from _spermq_sim import _simulation, swimmer_centreline
from spermtrack import Tracks
from spermtrack.windows import analyze_windows, psi_min_window_beats, split_windows, window_beat_frequencies


def _speed_change_track(f1: float = 20.0, f2: float = 25.0, seconds: float = 0.6, fps: float = 500.0) -> Tracks:
    """A simulated rolling cell whose beat goes from f1 to f2 Hz at ``seconds`` (positions and orientation continuous)."""
    sim = _simulation(2 * np.pi, 0.0, 0.3)
    a, meta = sim.track_table(fps=fps, duration_s=seconds, length_um=45.0, beat_hz=f1, track_id="c",
                              R0=Rotation.identity(), x0=(0.0, 0.0, 0.0))
    q_end = Rotation.from_quat(a[["qx", "qy", "qz", "qw"]].to_numpy()[-1])
    x_end = a[["x", "y", "z"]].to_numpy()[-1]
    b, _ = sim.track_table(fps=fps, duration_s=seconds, length_um=45.0, beat_hz=f2, track_id="c", R0=q_end, x0=x_end)
    b = b.iloc[1:].assign(t=b["t"].iloc[1:] + a["t"].iloc[-1])
    data = pd.concat([a, b], ignore_index=True)
    psi3 = meta["simulation"]["exact_track_units"]["psi3_deg"]  # the same cell at both rates
    meta = {k: v for k, v in meta.items() if k != "simulation"}
    meta.pop("beat_frequency_hz", None)
    meta["truth_psi3_deg"] = psi3
    return Tracks(data, meta)


def test_each_window_measures_its_own_beat_frequency():
    tracks = _speed_change_track()
    _, table = split_windows(tracks, n_beats=3, beat_frequency=22.0)  # the cut: one frequency for the track
    np.testing.assert_allclose(np.diff(table["t_start"]), 3 / 22.0)
    own = window_beat_frequencies(tracks, table)
    assert (own["track_beat_frequency_hz"] == 22.0).all()
    early = own[own["t_end"] < 0.6 - 0.05]
    late = own[(own["t_start"] > 0.6 + 0.05) & own["window_complete"]]
    assert len(early) >= 3 and len(late) >= 3
    assert (early["window_beat_frequency_source"] == "head phase").all()
    # the head's body-frame beat phase gives each window its own beat: within 2 % of the simulated one
    np.testing.assert_allclose(early["window_beat_frequency_hz"], 20.0, rtol=0.02)
    np.testing.assert_allclose(late["window_beat_frequency_hz"], 25.0, rtol=0.02)
    # and analyses with it: psi3 of every window inside a segment within 0.1 deg of the truth (with the
    # whole track's 22 Hz the windows at 20 and 25 Hz are off by up to 1 deg)
    res = analyze_windows(tracks, 3.0, beat_frequency=22.0, n_boot=0, n_jobs=1).set_index("window")
    inside = list(early["window"]) + list(late["window"])
    np.testing.assert_allclose(res.loc[inside, "psi3_deg"], tracks.meta["truth_psi3_deg"], atol=0.1)


def test_missing_orientation_rows_are_bridged():
    tracks = _speed_change_track()
    data = tracks.data.copy()
    data.loc[100:103, ["qw", "qx", "qy", "qz"]] = np.nan  # 4 frames without a head axis
    data.loc[400, "x"] = np.nan
    holed = Tracks(data, dict(tracks.meta))
    _, table = split_windows(holed, n_beats=3, beat_frequency=22.0)
    own = window_beat_frequencies(holed, table)
    assert (own["window_beat_frequency_source"] == "head phase").all()
    first = own[own["t_end"] < 0.55]
    np.testing.assert_allclose(first["window_beat_frequency_hz"], 20.0, rtol=0.02)


def test_positions_only_keep_the_track_frequency_and_say_so():
    tracks = _speed_change_track()
    data = tracks.data.drop(columns=["qw", "qx", "qy", "qz"])
    _, table = split_windows(Tracks(data, dict(tracks.meta)), n_beats=3, beat_frequency=22.0)
    own = window_beat_frequencies(Tracks(data, dict(tracks.meta)), table)
    assert (own["window_beat_frequency_hz"] == 22.0).all()
    assert (own["window_beat_frequency_source"] == "track (given)").all()


def test_centreline_windows_one_beat_each_and_psi_needs_three():
    truth = swimmer_centreline("human", duration_s=0.5)
    tracks = Tracks(truth.head, {"fps": 500.0, "beat_frequency_hz": 20.0}, centreline=truth.centreline)
    per_beat = analyze_windows(tracks, 1.0, n_boot=0, n_jobs=1)
    inner = per_beat[per_beat["window_complete"]].iloc[1:-1]  # the phase is least accurate at the record's ends
    assert (inner["window_beat_frequency_source"] == "centreline phase").all()
    np.testing.assert_allclose(inner["window_beat_frequency_hz"], 20.0, rtol=0.03)
    # psi: 25 samples per beat -> windows need 2 + 1/25 beats; 1 and 2 beats say so, 3 resolve it
    assert psi_min_window_beats(25.0) == pytest.approx(2.04)
    assert psi_min_window_beats(5.0) == pytest.approx(3.2)  # 16 samples at 5 samples per beat
    assert per_beat["psi3_deg"].isna().all()
    assert per_beat["status"].str.startswith("too short for psi").all()
    assert per_beat["status"].str.contains("--window-beats 3 or more").all()
    two = analyze_windows(tracks, 2.0, n_boot=0, n_jobs=1)
    assert two["psi3_deg"].isna().all() and two["status"].str.startswith("too short for psi").all()
    three = analyze_windows(tracks, 3.0, n_boot=0, n_jobs=1)
    done = three[three["window_complete"]]
    assert len(done) >= 2 and done["psi3_deg"].notna().all() and (done["status"] == "ok").all()
    whole = truth.meta["simulation"]["exact_track_units"]["psi3_deg"]
    np.testing.assert_allclose(done["psi3_deg"], whole, atol=3.0)
