"""The Gauss-Newton refinement of the precession axis and roll (spermtrack.observables.phase.refine).

Its iterations use the normal equations formed from sums over the basis (no per-sample
residuals) and stop once a step is at round-off (``CONVERGED_STEP``); the per-sample terms of
the bootstrap come from one explicit residual and Jacobian at the end. Stopping early must not
move the estimates: the same tracks refined for the full ``n_iter`` steps agree to 1e-12.
"""
import numpy as np
import pandas as pd
import pytest

from spermtrack import Tracks
from spermtrack.observables import estimate, phase

from _observables_helpers import Screw

COLUMNS = ["nx", "ny", "nz", "dT_rot_beats", "psi1_deg", "psi2_deg", "psi3_deg", "dT_rot_beats_se", "psi3_deg_se"]


def _noisy_population(n_tracks: int = 6) -> Tracks:
    frames = []
    for k in range(n_tracks):
        sc = Screw(theta_deg=20 + 15 * k, n=(0.3 + 0.1 * k, -0.2, 0.93), v=3.0)
        frames.append(sc.table(fps=137.0, beats=40, track_id=f"s{k}", noise_pos=0.2, noise_orient_deg=2.0,
                               rng=np.random.default_rng(k)))
    return Tracks(pd.concat(frames, ignore_index=True),
                  {"fps": 137.0, "beat_frequency_hz": 10.0, "units": {"length": "um", "time": "s"}})


def _counting(monkeypatch) -> list:
    calls = []
    original = phase.corotating_many

    def counted(*args, **kwargs):
        calls.append(args[1].shape[0])
        return original(*args, **kwargs)

    monkeypatch.setattr(phase, "corotating_many", counted)
    return calls


def test_early_stop_changes_nothing_and_saves_iterations(monkeypatch):
    tracks = _noisy_population()
    calls = _counting(monkeypatch)
    early = estimate(tracks, seed=1)
    n_early = sum(1 for s in calls if s == 4)  # refine's four frames per evaluation
    calls.clear()
    monkeypatch.setattr(phase, "CONVERGED_STEP", -1.0)  # never converged: every one of the n_iter steps
    full = estimate(tracks, seed=1)
    n_full = sum(1 for s in calls if s == 4)
    assert (early["status"] == "ok").all()
    assert n_early < n_full  # the noisy tracks converge (linearly, about 100x per step) before step 6
    for c in COLUMNS:
        np.testing.assert_allclose(early[c], full[c], rtol=1e-10, atol=1e-12, err_msg=c)


@pytest.mark.parametrize("theta_deg", [25.0, -60.0, 150.0])
def test_refinement_recovers_the_axis_of_a_noise_free_screw(theta_deg):
    sc = Screw(theta_deg=theta_deg)
    tracks = Tracks(sc.table(fps=137.0, beats=30, track_id="a"),
                    {"fps": 137.0, "beat_frequency_hz": sc.beat_hz, "units": {"length": "um", "time": "s"}})
    row = estimate(tracks, n_boot=20).iloc[0]
    n = row[["nx", "ny", "nz"]].to_numpy(float)
    assert abs(abs(n @ sc.nvec) - 1) < 1e-12
    assert row["dT_rot_beats"] == pytest.approx(360 / abs(theta_deg), rel=1e-10)


def test_a_track_gets_the_same_numbers_in_any_batch():
    """Each track stops refining on its own: a track estimated with others of its length (one batch,
    as in one process) gets the numbers it gets alone (as in a worker's partition), bit for bit.
    (With the chunk's tracks stopping together, the example cells differed by up to 2.4e-9.)"""
    from pathlib import Path

    from spermtrack.io import read_tracks

    tracks = read_tracks(Path(__file__).resolve().parents[1] / "examples" / "example_tracks.csv")
    assert tracks.data.groupby("track_id").size().nunique() == 1  # one batch of 7 equal-length tracks
    together = estimate(tracks, n_boot=10)
    alone = pd.concat([estimate(tracks.subset([t]), n_boot=10) for t in tracks.track_ids], ignore_index=True)
    assert (together["status"] == "ok").sum() >= 5
    pd.testing.assert_frame_equal(alone, together, check_exact=True)
