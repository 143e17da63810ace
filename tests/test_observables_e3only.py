"""Observables of tracks that carry only the head axis e3 (regression: psi3 was biased low).

Simulated cells (regularized-Stokeslet ``sim``) sampled like the bundled examples (45 um,
10 Hz beat, 50 fps, 10 s, 0.3 um and 3 deg noise, random lab orientation), once with the
full orientation and once reduced to e3. With e3 alone, psi3, the precession axis and the
roll modulo 360 deg per beat are determined; the whole turns per beat are not (a spin of
one turn per beat about e3 leaves e3(t) unchanged), so dT_rot is the slow alias.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

import sim
from spermtrack import Tracks
from spermtrack.io import read_tracks
from spermtrack.observables import estimate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "example_tracks.csv"
SAMPLING = dict(fps=50.0, duration_s=10.0, length_um=45.0, beat_hz=10.0, noise_pos=0.3, noise_orient_deg=3.0)
# (B, alpha, k): roll per beat from ~40 deg (slow rotator) to ~320 deg (fast: aliases to ~-40 deg)
POINTS = [(0.38, 0.08, 2 * np.pi), (0.0, 0.3, 2 * np.pi), (0.15, 0.45, 1.6 * np.pi), (0.0, 0.7, 2 * np.pi)]


def e3_only(tracks: Tracks) -> Tracks:
    """The same tracks with the orientation reduced to the head axis e3."""
    m = Tracks.rotations(tracks.data).as_matrix()
    d = tracks.data.drop(columns=["qw", "qx", "qy", "qz"]).copy()
    d[["e3x", "e3y", "e3z"]] = m[:, :, 2]
    return Tracks(d, tracks.meta)


def slow_alias_dT(roll_deg: np.ndarray) -> np.ndarray:
    """dT_rot [beats] of the roll wrapped into [-180, 180] deg per beat."""
    return 360.0 / np.abs(np.remainder(np.asarray(roll_deg, float) + 180.0, 360.0) - 180.0)


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.abs((a * b).sum(-1)), 0, 1)))


@pytest.fixture(scope="module")
def simulations():
    return [sim.simulate(sim.XYZWaveform(k=k, B=B, alpha=alpha)) for B, alpha, k in POINTS]


def _tracks(simulations, noise: bool, seed: int = 7):
    rng = np.random.default_rng(seed)
    frames, exact = [], []
    for i, s in enumerate(simulations):
        kw = dict(SAMPLING) if noise else dict(SAMPLING, noise_pos=0.0, noise_orient_deg=0.0)
        df, meta = s.track_table(track_id=f"c{i}", R0=Rotation.random(random_state=int(rng.integers(2**31))),
                                 x0=rng.uniform(-100, 100, 3), seed=int(rng.integers(2**31)), **kw)
        frames.append(df)
        exact.append(meta["simulation"]["exact_track_units"])
    meta = {k: v for k, v in meta.items() if k != "simulation"}
    return Tracks(pd.concat(frames, ignore_index=True), meta), exact


@pytest.fixture(scope="module")
def noisy(simulations):
    tr, exact = _tracks(simulations, noise=True)
    return estimate(tr, n_boot=100), estimate(e3_only(tr), n_boot=100), exact


def test_e3_only_psi3_matches_exact_and_full(noisy):
    full, e3, exact = noisy
    assert (e3["orientation"] == "e3").all() and e3["status"].str.contains("only e3 known").all()
    psi_true = np.array([x["psi3_deg"] for x in exact])
    err = e3["psi3_deg"].to_numpy() - psi_true
    se = e3["psi3_deg_se"].to_numpy()
    assert np.all(np.abs(err) <= 0.5), err          # was 2-4 deg too low before the fix
    assert np.all(np.abs(err) <= 3 * se), (err, se)
    # e3-only and full orientation see the same psi3 data: far closer than either's uncertainty
    d = e3["psi3_deg"].to_numpy() - full["psi3_deg"].to_numpy()
    assert np.all(np.abs(d) <= 0.25 * se), (d, se)
    assert np.allclose(se, full["psi3_deg_se"], rtol=0.3)
    assert np.isnan(e3["psi1_deg"]).all() and np.isnan(e3["psi2_deg"]).all()


def test_e3_only_axis_matches_full_and_exact(noisy):
    full, e3, exact = noisy
    n_e3, n_full = e3[["nx", "ny", "nz"]].to_numpy(), full[["nx", "ny", "nz"]].to_numpy()
    n_true = np.array([x["precession_axis"] for x in exact])
    # both signed along the progressive direction: the same sign, not just the same line
    assert np.all((n_e3 * n_full).sum(1) > 0)
    assert np.all(angle_deg(n_e3, n_full) < 1.0), angle_deg(n_e3, n_full)
    assert np.all(angle_deg(n_e3, n_true) < 1.5), angle_deg(n_e3, n_true)


def test_e3_only_dT_rot_is_the_slow_alias_of_the_full_roll(noisy):
    full, e3, exact = noisy
    roll = np.array([x["roll_per_beat_deg"] for x in exact])
    assert np.any(np.abs(roll) > 180) and np.any(np.abs(roll) < 90)  # both kinds of rotator are covered
    dT_full = full["dT_rot_beats"].to_numpy()
    assert np.allclose(dT_full, 360 / np.abs(roll), rtol=2e-3)
    # e3 fixes the roll modulo 360 deg per beat: the alias of the full estimate, 1/(1 - 1/dT) when it exceeds 180
    alias = slow_alias_dT(360.0 / dT_full * np.sign(roll))
    dT_e3, se = e3["dT_rot_beats"].to_numpy(), e3["dT_rot_beats_se"].to_numpy()
    assert np.all(np.abs(dT_e3 - alias) <= np.maximum(4 * se, 2e-3 * alias)), (dT_e3, alias, se)
    assert np.allclose(dT_e3, slow_alias_dT(roll), rtol=3e-3)
    assert np.allclose(dT_e3[np.abs(roll) < 180], dT_full[np.abs(roll) < 180], rtol=3e-3)
    # the head centre follows the slow branch either way: the path observables do not change
    for col in ("dT_tra_beats", "pitch", "progressive_speed", "helix_radius"):
        assert np.allclose(e3[col], full[col], rtol=1e-9), col


def test_e3_only_noise_free_equals_full(simulations):
    tr, exact = _tracks(simulations, noise=False)
    full, e3 = estimate(tr, n_boot=0), estimate(e3_only(tr), n_boot=0)
    assert np.allclose(e3["psi3_deg"], full["psi3_deg"], atol=1e-6)
    assert np.all(angle_deg(e3[["nx", "ny", "nz"]].to_numpy(), full[["nx", "ny", "nz"]].to_numpy()) < 1e-4)
    roll = np.array([x["roll_per_beat_deg"] for x in exact])
    assert np.allclose(e3["dT_rot_beats"], slow_alias_dT(roll), rtol=1e-4)


def test_bundled_examples_e3_only_psi3_agrees_with_full():
    """The lead's reproduction: examples/example_tracks.csv reduced to e3."""
    tr = read_tracks(EXAMPLES)
    full, e3 = estimate(tr, n_boot=50), estimate(e3_only(tr), n_boot=50)
    exact = np.array([c["exact"]["psi3_deg"] for c in tr.meta["simulation"]["cells"].values()])
    assert np.all(np.abs(e3["psi3_deg"] - full["psi3_deg"]) <= 0.25 * e3["psi3_deg_se"])
    assert np.all(np.abs(e3["psi3_deg"].to_numpy() - exact) <= 0.5)


def test_e3_only_and_full_agree_at_a_non_integer_number_of_samples_per_beat(simulations):
    """50 fps, 11.3 Hz (4.42 samples per beat): a phase bin then spans many sample phases, and the
    noise shrinkage of xi3 must be measured in the frame turning with xi3's own winding (which
    often differs from the body's by a turn per beat); in the body's frame full-orientation psi3
    came out 0.75 deg below the e3-only value here."""
    rng = np.random.default_rng(3)
    frames, exact = [], []
    for i, s in enumerate(simulations):
        df, meta = s.track_table(track_id=f"c{i}", **dict(SAMPLING, beat_hz=11.3), seed=int(rng.integers(2**31)),
                                 R0=Rotation.random(random_state=int(rng.integers(2**31))))
        frames.append(df)
        exact.append(meta["simulation"]["exact_track_units"])
    tr = Tracks(pd.concat(frames, ignore_index=True), {k: v for k, v in meta.items() if k != "simulation"})
    full, e3 = estimate(tr, n_boot=50), estimate(e3_only(tr), n_boot=50)
    se = e3["psi3_deg_se"].to_numpy()
    assert np.all(np.abs(e3["psi3_deg"].to_numpy() - full["psi3_deg"].to_numpy()) <= se)
    # (not compared with the exact psi3 here: with 4 phase bins of a quarter beat both estimates of
    # the slow, asymmetric cell share a bias of about -1.2 deg from the beat wobble inside a bin)
    roll = np.array([x["roll_per_beat_deg"] for x in exact])
    assert np.allclose(e3["dT_rot_beats"], slow_alias_dT(roll), rtol=3e-3)
