"""The stored path-mode classifier: no pickle, hash-verified, equal to scikit-learn, refitted only on a new table."""
import json

import numpy as np
import pandas as pd
import pytest
from sklearn.datasets import make_classification
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

from spermtrack.classify import model as M
from spermtrack.classify.forest import ModelFileError, TreeEnsemble, file_sha256


@pytest.mark.parametrize("n_classes", [2, 4])
def test_tree_arrays_reproduce_sklearn_probabilities(n_classes):
    X, y = make_classification(600, 6, n_informative=4, n_classes=n_classes, random_state=1)
    X[::7, 2] = np.nan  # missing values: learnt direction
    with threadpool_limits(1):  # small fit: one OpenMP thread on a shared machine
        hgb = HistGradientBoostingClassifier(max_iter=40, random_state=0).fit(X, y)
    ens = TreeEnsemble.from_sklearn(hgb, {"n_features": 6})
    Xt, _ = make_classification(300, 6, n_informative=4, n_classes=n_classes, random_state=2)
    Xt[::5, 0] = np.nan  # missing where training had none: the larger side
    np.testing.assert_allclose(ens.predict_proba(Xt), hgb.predict_proba(Xt), rtol=0, atol=1e-12)


def test_estimator_passes_sklearn_check_estimator():
    from sklearn.utils.estimator_checks import check_estimator

    check_estimator(M.PathModeClassifier(max_iter=30))  # raises on the first failed check


def _fitted(rng, n=300):
    X = pd.DataFrame(rng.normal(size=(n, len(M.CLASSIFIER_FEATURES))), columns=M.CLASSIFIER_FEATURES)
    y = np.where(X.iloc[:, 0] > 0.3, "TR", np.where(X.iloc[:, 1] > 0, "HL", "SR"))
    return X, y, M.PathModeClassifier(max_iter=30, min_confidence=0.5).fit(X, y)


def test_save_load_round_trip_is_exact_and_pickle_free(tmp_path, rng):
    X, y, clf = _fitted(rng)
    path = clf.save(tmp_path / "m.npz", "sha256:abc")
    with np.load(path, allow_pickle=False) as f:  # numbers only: loading can run no code
        assert all(f[k].dtype != object for k in f.files)
    back = M.PathModeClassifier.load(path)
    assert back.get_params() == clf.get_params()
    assert list(back.classes_) == list(clf.classes_) and back.n_features_in_ == clf.n_features_in_
    np.testing.assert_array_equal(back.predict_proba(X), clf.predict_proba(X))
    np.testing.assert_array_equal(back.predict(X), clf.predict(X))
    assert back.ensemble_.meta["training_sha256"] == "sha256:abc"


def test_modified_or_garbled_model_files_are_refused_with_the_file_named(tmp_path, rng):
    _, _, clf = _fitted(rng)
    path = clf.save(tmp_path / "m.npz")
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    edited = dict(arrays, value=arrays["value"] * 1.01)  # a retouched model keeps its old hash
    np.savez(tmp_path / "edited.npz", **edited)
    with pytest.raises(ModelFileError, match="edited.npz: content hash mismatch"):
        M.PathModeClassifier.load(tmp_path / "edited.npz")
    meta = json.loads(arrays["header"].tobytes())
    meta["format_version"] = 99
    np.savez(tmp_path / "future.npz", **dict(arrays, header=np.frombuffer(json.dumps(meta).encode(), np.uint8)))
    with pytest.raises(ModelFileError, match="future.npz: model format version 99"):
        M.PathModeClassifier.load(tmp_path / "future.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="junk.npz: not a spermtrack"):
        M.PathModeClassifier.load(tmp_path / "junk.npz")
    loop = TreeEnsemble(**{k: arrays[k] for k in arrays if k != "header"}, meta={"n_features": 7})
    loop.left = loop.left.copy()
    loop.left[np.flatnonzero(~loop.is_leaf)[-1]] = 0  # a child pointing back to the root
    loop.save(tmp_path / "loop.npz")
    with pytest.raises(ModelFileError, match="child index"):
        TreeEnsemble.load(tmp_path / "loop.npz")


def test_bundled_model_is_the_fit_of_the_bundled_table():
    clf = M.PathModeClassifier.load(M.bundled_model_path())
    assert clf.ensemble_.meta["training_sha256"] == file_sha256(M.training_table_path()), \
        "stale bundled model: run `python -m spermtrack.classify.train --model-only`"
    table = M.load_training_table()
    fresh = M.fit_training_table()
    # the same fit up to scikit-learn's version (its gradient boosting changes in the last digits
    # between releases: 6e-3 at most in a probability from 1.6 to 1.9): every row gets the same mode
    p_bundled, p_fresh = clf.predict_proba(table), fresh.predict_proba(table)
    np.testing.assert_allclose(p_bundled, p_fresh, rtol=0, atol=0.02)
    assert (p_bundled.argmax(axis=1) == p_fresh.argmax(axis=1)).all()
    assert clf.min_confidence == M.DEFAULT_MIN_CONFIDENCE


def test_default_classifier_refits_only_when_the_table_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("SPERMTRACK_CACHE", str(tmp_path / "cache"))
    M._default.cache_clear()
    fits = []
    real_fit = M.fit_training_table
    monkeypatch.setattr(M, "fit_training_table", lambda p=None: fits.append(p) or real_fit(p))
    M.default_classifier()  # bundled table: the bundled model, no fit
    assert fits == []
    table = M.load_training_table().iloc[::2]
    own = tmp_path / "table.csv"
    table.to_csv(own, index=False)
    first = M.default_classifier(own)
    assert len(fits) == 1 and first.n_training_rows_ == len(table)
    assert len(list((tmp_path / "cache").glob("mode_classifier-*.npz"))) == 1
    M._default.cache_clear()  # a new process: loads the cached refit
    second = M.default_classifier(own)
    assert len(fits) == 1
    np.testing.assert_array_equal(second.predict_proba(table), first.predict_proba(table))
    table.iloc[::2].to_csv(own, index=False)  # the table changed: refit
    M.default_classifier(own)
    assert len(fits) == 2
    assert M.default_classifier(own, min_confidence=0.8).min_confidence == 0.8
    M._default.cache_clear()
