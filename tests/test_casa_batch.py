"""Stacked CASA (many tracks of equal length in one array) equals the one-track computation."""
import numpy as np
import pandas as pd
import pytest

from spermtrack import Tracks
from spermtrack.casa import casa
from spermtrack.casa import driver as D
from spermtrack.casa.batch import sign_changes_stacked, stacked_parameters
from spermtrack.casa.geometry import sign_changes
from spermtrack.casa.parameters import PARAMETERS, casa_parameters

from _casa_helpers import as_tracks, helix, sinusoid


def _variety(rng, dims=3):
    """Short and long, noisy and exact, still, straight, down-the-axis and broken tracks."""
    paths = {}
    for i in range(40):
        n = int(rng.choice([3, 4, 5, 8, 20, 21, 60]))
        p = np.cumsum(rng.normal(size=(n, dims)), axis=0) + rng.uniform(-50, 50, dims)
        paths[f"walk{i:02d}"] = p
    paths["still"] = np.ones((20, dims))
    paths["line"] = np.outer(np.arange(20.0), np.ones(dims))
    if dims == 3:
        paths["helix"] = helix(fps=100.0, duration=0.2)  # 21 samples, ten per turn
        paths["axis"] = helix(fps=100.0, duration=0.2, v=0.0)  # seen down its axis: average path still
    else:
        paths["wiggle"] = sinusoid(fps=100.0, duration=0.2)
    gap = np.cumsum(rng.normal(size=(20, dims)), axis=0)
    gap[7] = np.nan
    paths["gap"] = gap
    paths["two"] = rng.normal(size=(2, dims))
    return paths


@pytest.mark.parametrize("dims,view", [(3, "z"), (3, "x"), (3, (1.0, 2.0, 0.5)), (2, "z")])
def test_casa_table_equals_the_track_by_track_rows(rng, dims, view):
    tracks = as_tracks(_variety(rng, dims), fps=100.0, meta={"beat_frequency_hz": 20.0})
    data = tracks.data.copy()
    jitter = data["track_id"] == "walk03"
    data.loc[jitter & (data.groupby("track_id").cumcount() == 2), "t"] += 0.004  # off the 1/fps grid
    tracks = Tracks(data, tracks.meta)
    got = casa(tracks, view_axis=view)
    th = D.CasaThresholds()
    axis = view if isinstance(view, str) else tuple(view)
    from spermtrack.conditioning import conditioning_counts, motility_state
    from spermtrack.species import get_species

    preset = get_species(tracks.meta)
    species = (preset.name, preset.hyperactivation, preset.status)
    states = motility_state(tracks)
    motility = dict(zip(states["track_id"], states["motility"]))
    want = pd.DataFrame([D._one_track(str(tid), g, tracks.is_3d, 100.0, float(got["window_s"].iloc[0]), axis,
                                      "default", D._class_scales(tracks), th, species, motility.get(str(tid)),
                                      conditioning_counts(tracks, str(tid))) for tid, g in tracks],
                        columns=D.COLUMNS)
    for c in ["hyperactivated_3d", "hyperactivated_2d", "class_disagree"]:
        want[c] = want[c].astype("boolean")
    pd.testing.assert_frame_equal(got, want, check_exact=False, rtol=1e-9, atol=1e-12)
    assert "time steps do not match" in got.set_index("track_id").loc["walk03", "casa_status"]
    assert "non-finite positions" in got.set_index("track_id").loc["gap", "casa_status"]


@pytest.mark.parametrize("w", [1, 2, 3, 4, 5, 9, 30])
def test_stacked_parameters_match_casa_parameters(rng, w):
    P = np.cumsum(rng.normal(size=(25, 30, 3)), axis=1)
    values, notes = stacked_parameters(P, 50.0, w)
    for i, p in enumerate(P):
        one = casa_parameters(p, 50.0, w / 50.0)
        np.testing.assert_allclose([values[k][i] for k in PARAMETERS], [one[k] for k in PARAMETERS],
                                   rtol=1e-10, atol=1e-12, equal_nan=True)
        assert notes[i] == one["note"]


def test_sign_changes_skip_zeros_like_the_one_track_rule(rng):
    v = rng.integers(-1, 2, size=(200, 15)).astype(float) * rng.uniform(0.5, 2, size=(200, 15))
    assert sign_changes_stacked(v).tolist() == [sign_changes(row) for row in v]
