"""The path-mode classifier: scikit-learn API, abstaining, the bundled library, simulated swimmers."""
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from sklearn.base import clone

from spermtrack import Tracks
from spermtrack.classify import MODES, PathModeClassifier, classify, default_classifier, path_features, rule_mode
from spermtrack.classify.library import Point, label_point, simulate_point
from spermtrack.classify.model import load_training_table
from spermtrack.classify.synthetic import MODE_EXAMPLES, screw_track


def _analytic_library(rng, n=12):
    """Noisy, resampled, rotated analytic tracks of every mode, labelled by the rules on the clean copy."""
    frames, labels = [], []
    for mode, par in MODE_EXAMPLES.items():
        for i in range(n):
            kw = dict(beats=rng.uniform(12, 40), fps=float(np.exp(rng.uniform(np.log(50), np.log(500)))),
                      rotation=Rotation.random(rng=rng), offset=rng.uniform(-50, 50, 3))
            seed = int(rng.integers(2**31))
            clean = screw_track(**par, **{**kw, "fps": 240.0}, track_id=f"{mode}{i}")  # 24 samples per beat
            labels.append(rule_mode(path_features(Tracks(clean, {"beat_frequency_hz": 10.0}))).iloc[0])
            frames.append(screw_track(**par, **kw, noise_um=rng.uniform(0, 0.3), seed=seed, track_id=f"{mode}{i}"))
    tracks = Tracks(pd.concat(frames, ignore_index=True), {"beat_frequency_hz": 10.0})
    feats = path_features(tracks).set_index("track_id").loc[[f"{m}{i}" for m in MODE_EXAMPLES for i in range(n)]]
    return feats.reset_index(), np.array(labels)


def test_sklearn_estimator_protocol_and_fit_predict(rng):
    feats, labels = _analytic_library(rng)
    clf = PathModeClassifier(max_iter=50, min_samples_leaf=3)
    assert clone(clf).get_params()["max_iter"] == 50
    clf.fit(feats.iloc[::2], labels[::2])
    proba = clf.predict_proba(feats.iloc[1::2])
    assert proba.shape == (len(feats.iloc[1::2]), len(MODES))
    assert np.allclose(proba.sum(axis=1), 1.0)
    pred = clf.predict(feats.iloc[1::2])
    assert np.mean(pred == labels[1::2]) >= 0.9


def test_abstains_without_features_or_on_weak_evidence(rng):
    feats, labels = _analytic_library(rng, n=6)
    clf = PathModeClassifier(max_iter=30, min_samples_leaf=3).fit(feats, labels)
    # a missing feature is routed by the trees as in scikit-learn's histogram boosting (the
    # classify driver, not the estimator, reports tracks without features as unclassified)
    broken = feats.copy()
    broken.loc[0, "roll_deg_per_beat"] = np.nan
    p = clf.predict_proba(broken)
    assert np.isfinite(p).all() and np.allclose(p.sum(axis=1), 1.0)
    assert clf.predict(broken)[0] in clf.classes_
    picky = clone(clf).set_params(min_confidence=1.01).fit(feats, labels)
    assert (picky.predict(feats) == "unclassified").all()
    cautious = clone(clf).set_params(min_confidence=0.9).fit(feats, labels)
    conf = cautious.predict_proba(feats).max(axis=1)
    assert ((cautious.predict(feats) == "unclassified") == (conf < 0.9)).all()
    with pytest.raises(ValueError, match="no usable training rows"):
        PathModeClassifier().fit(feats, np.full(len(feats), "unclassified"))


def test_bundled_library_covers_every_mode_and_refits_without_pickle():
    table = load_training_table()
    assert set(table["label"]) >= set(MODES)
    clean = table[~table["augmented"].astype(bool)]
    clf = default_classifier()
    assert clf is default_classifier()  # cached in memory
    agree = np.mean(clf.predict(clean) == clean["label"].to_numpy())
    assert agree >= 0.98


def _sim_tracks(res, fps, beat_hz=10.0, beats=60.0, seed=0, noise=0.0, track_id="sim"):
    rng = np.random.default_rng(seed)
    df, meta = res.track_table(fps=fps, duration_s=beats / beat_hz, length_um=45.0, beat_hz=beat_hz,
                               track_id=track_id, R0=Rotation.random(rng=rng), x0=rng.uniform(-100, 100, 3),
                               noise_pos=noise, seed=seed)
    df["t"] += rng.uniform(0, 50)
    return df, {k: v for k, v in meta.items() if k != "simulation"}


@pytest.mark.parametrize("point,expected", [
    (Point("xyz", 0.0, 0.0), "SR"), (Point("xyz", 0.3, 0.0), "CR"), (Point("xyz", 0.05, 0.0, np.pi), "CR"),
    (Point("kappa", 0.0, 0.0), "SR"), (Point("kappa", 0.3, 0.0), "CR"),
])
def test_planar_beats_are_straight_or_circular_ribbons(point, expected):
    res = simulate_point(point)
    assert label_point(res)[0] == expected
    frames = []
    for i, fps in enumerate([50.0, 100.0, 500.0]):
        df, meta = _sim_tracks(res, fps, seed=i, track_id=f"fps{fps:g}")
        frames.append(df)
    table = classify(Tracks(pd.concat(frames, ignore_index=True), meta))
    # (the rules alone may miss a 6e-4 deg/beat turn on a coarsely resampled track; the classifier must not)
    assert (table["mode"] == expected).all(), table[["track_id", "mode", "mode_rule", "mode_confidence"]]


@pytest.mark.parametrize("point", [Point("xyz", 0.0, 0.01), Point("xyz", 0.1, 0.1), Point("xyz", 0.1, 0.4),
                                   Point("kappa", 0.6, 0.3)])
def test_rotation_translation_time_shift_and_frame_rate_never_change_the_mode(point):
    res = simulate_point(point)
    label, _ = label_point(res)
    rot = res.exact["dT_rot_beats"]
    beats = float(np.clip(3 * rot, 40, 300))
    frames = []
    for i, fps in enumerate([50.0, 50.0, 120.0, 500.0]):
        df, meta = _sim_tracks(res, fps, beats=beats, seed=10 + i, track_id=f"v{i}")
        frames.append(df)
    table = classify(Tracks(pd.concat(frames, ignore_index=True), meta))
    assert set(table["mode_rule"]) == {label}
    assert set(table["mode"]) == {label}, table[["track_id", "mode", "mode_confidence"]]


def test_classify_table_columns_and_reasons():
    frames = [screw_track(**MODE_EXAMPLES["TR"], beats=30, track_id="ok"),
              screw_track(**MODE_EXAMPLES["TR"], beats=2, track_id="short")]
    table = classify(Tracks(pd.concat(frames, ignore_index=True), {"beat_frequency_hz": 10.0}))
    assert list(table.columns[:5]) == ["track_id", "mode", "mode_confidence", "mode_status", "mode_rule"]
    assert [f"p_{m}" for m in MODES] == [c for c in table.columns if c.startswith("p_")]
    assert "path_roll_deg_per_beat" in table.columns
    short = table.set_index("track_id").loc["short"]
    assert short["mode"] == "unclassified" and short["mode_status"].startswith("too short")
    assert table.attrs["units"]["path_roll_deg_per_beat"] == "deg/beat"


@pytest.mark.slow
def test_held_out_grid_agreement_clean_and_noisy():
    """Acceptance: >= 98 % agreement with the rules on clean held-out tracks, >= 90 % with
    sigma_pos = 0.2 um at 50 fps over three orientation periods (subset of the held-out grid)."""
    from spermtrack.classify.evaluate import confusion, evaluation_table
    from spermtrack.classify.library import grid_points

    pts = grid_points(4, 8, ks=(2 * np.pi,), offset=True)
    cms = confusion(evaluation_table(pts, workers=2), default_classifier())
    assert cms["clean"].attrs["accuracy"] >= 0.98
    assert cms["noisy"].attrs["accuracy"] >= 0.90
