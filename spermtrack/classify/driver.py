"""``classify(tracks)``: path mode, confidence, class probabilities and features per track."""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..tracks import Tracks
from .features import FEATURE_COLUMNS, features_ok, path_features
from .model import PathModeClassifier, default_classifier
from .rules import MODES, UNCLASSIFIED, rule_mode

#: Prefix of the feature columns in the :func:`classify` table (keeps them apart from the
#: observables' columns when the tables are joined on ``track_id``).
FEATURE_PREFIX = "path_"


def _mode_columns(clf: PathModeClassifier, proba: np.ndarray) -> np.ndarray:
    """Probabilities in the column order of :data:`MODES` (0 for a mode the classifier never saw)."""
    out = np.zeros((len(proba), len(MODES)))
    for j, c in enumerate(clf.classes_):
        if c not in MODES:
            raise ValueError(f"classifier class {c!r} is not a path mode {MODES}")
        out[:, MODES.index(c)] = proba[:, j]
    return out


def classify(tracks: Tracks, classifier: PathModeClassifier | None = None, beat_frequency: float | dict | None = None,
             min_confidence: float | None = None, n_jobs: int | None = 1, scheduler=None) -> pd.DataFrame:
    """Path mode (SR, CR, HR, TR, SS, HL) of every track, one row per track.

    Parameters
    ----------
    tracks : Tracks
        3D tracks; the beat frequency comes from the sidecar (``beat_frequency_hz``) or is
        estimated per track.
    classifier : PathModeClassifier, optional
        Default: :func:`~spermtrack.classify.model.default_classifier` (fitted on the bundled
        simulated library at first use, cached).
    beat_frequency : float or dict, optional
        Beats per time unit for all tracks, or per track id (overrides the sidecar).
    min_confidence : float, optional
        Override the classifier's abstain threshold.
    n_jobs : int or None
        Worker processes (1: this process; 0 or None: all available cores; used from
        :data:`spermtrack.parallel.MIN_PARALLEL_ROWS` rows); the result does not depend on it.
    scheduler : None, "local", str or distributed.Client
        Run on a Dask cluster instead (:mod:`spermtrack.parallel`), partitioned by whole tracks;
        same result.

    Returns
    -------
    DataFrame with columns

    * ``track_id``;
    * ``mode``: SR, CR, HR, TR, SS, HL or ``"unclassified"``;
    * ``mode_confidence``: the winning class probability (NaN without features);
    * ``mode_status``: ``"ok"`` (possibly with a note, e.g. ``"ok; 3 rows with missing t/x/y/z
        left out"``), or why the track is unclassified (too short, too coarse, 2D, weak evidence);
    * ``mode_rule``: the rule-based label of the same features (the definition; on noisy or short
        tracks the classifier is the better estimate);
    * ``p_SR .. p_HL``: class probabilities;
    * the features (:mod:`spermtrack.classify.features`) prefixed ``path_``.
    """
    from ..parallel import map_partitions, parallel_worth_it

    clf = classifier if classifier is not None else default_classifier()
    if parallel_worth_it(tracks, n_jobs, scheduler):
        return map_partitions(classify, tracks, n_jobs=n_jobs, scheduler=scheduler, classifier=clf,
                              beat_frequency=beat_frequency, min_confidence=min_confidence)
    feats = path_features(tracks, beat_frequency=beat_frequency)
    ok = features_ok(feats)
    proba = np.full((len(feats), len(MODES)), np.nan)
    if ok.any():  # tracks without usable features are reported, not guessed
        proba[ok] = _mode_columns(clf, clf.predict_proba(feats[ok]))
    conf = np.nanmax(np.where(np.isfinite(proba), proba, -np.inf), axis=1)
    conf = np.where(np.isfinite(conf), conf, np.nan)
    threshold = clf.min_confidence if min_confidence is None else min_confidence
    best = np.nanargmax(np.nan_to_num(proba, nan=-1.0), axis=1)
    mode = np.array([MODES[b] for b in best], dtype=object)
    status = feats["feature_status"].astype(str).to_numpy(dtype=object)
    weak = ok & ~(conf >= threshold)
    status = np.where(weak, [f"weak evidence: best mode {m} with probability {c:.2f} < {threshold:g}"
                             for m, c in zip(mode, conf)], status)
    mode[~ok | weak] = UNCLASSIFIED
    out = pd.DataFrame({"track_id": feats["track_id"], "mode": mode, "mode_confidence": conf,
                        "mode_status": status, "mode_rule": rule_mode(feats).to_numpy()})
    for j, m in enumerate(MODES):
        out[f"p_{m}"] = proba[:, j]
    rest = feats[[c for c in FEATURE_COLUMNS if c != "track_id"]].add_prefix(FEATURE_PREFIX)
    out = pd.concat([out, rest.reset_index(drop=True)], axis=1)
    units = {FEATURE_PREFIX + k: v for k, v in feats.attrs.get("units", {}).items()}
    out.attrs["units"] = {"mode_confidence": "1", **{f"p_{m}": "1" for m in MODES}, **units}
    return out
