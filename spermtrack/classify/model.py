"""The path-mode classifier: boosted trees on the path features, with an abstain option.

The fitted model ships with the package as plain arrays (``spermtrack/data/mode_classifier.npz``,
a :class:`~spermtrack.classify.forest.TreeEnsemble`: numbers and a JSON header, no pickle,
verified by a sha256 content hash on load). It records the sha256 of the training feature
table it was fitted on (``spermtrack/data/mode_training_features.csv``, made by
``python -m spermtrack.classify.train``); :func:`default_classifier` uses it while that hash
matches, and refits (about 1.5 s) only when the training table differs, keeping the refit in
the user cache directory so that the next process loads it.
"""
from __future__ import annotations

import os
import warnings
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, ClassifierMixin

from .features import MODEL_FEATURES
from .forest import ModelFileError, TreeEnsemble, file_sha256
from .rules import UNCLASSIFIED

TRAINING_TABLE = "mode_training_features.csv"
#: The fitted default model (made by ``python -m spermtrack.classify.train --model-only``).
MODEL_FILE = "mode_classifier.npz"
#: Classifier inputs: the dimensionless path features plus the track length in beats (how
#: much a small roll or a few loops can be trusted).
CLASSIFIER_FEATURES = [*MODEL_FEATURES, "n_beats"]
#: Abstain threshold of :func:`default_classifier` and of the ``classify`` command.
DEFAULT_MIN_CONFIDENCE = 0.6
_PARAMS = ("min_confidence", "max_iter", "learning_rate", "max_leaf_nodes", "min_samples_leaf",
           "l2_regularization", "random_state")


def _validate(est, X, reset: bool):
    try:  # scikit-learn >= 1.6
        from sklearn.utils.validation import validate_data
    except ImportError:  # pragma: no cover - older scikit-learn
        return est._validate_data(X, reset=reset, force_all_finite="allow-nan", dtype=float)
    return validate_data(est, X, reset=reset, ensure_all_finite="allow-nan", dtype=float)


class PathModeClassifier(ClassifierMixin, BaseEstimator):
    """Gradient-boosted trees on the path features, abstaining when the evidence is weak.

    Parameters
    ----------
    features : list of str, optional
        Feature columns taken from a DataFrame (default :data:`CLASSIFIER_FEATURES`: the path
        features of :data:`spermtrack.classify.MODEL_FEATURES` and ``n_beats``, when the
        DataFrame has them all; otherwise every column of ``X`` is a feature, as for arrays).
    min_confidence : float
        Smallest winning class probability reported as a class; below it ``predict`` says
        ``"unclassified"``. Default 0 (never abstain: a plain scikit-learn classifier);
        :func:`default_classifier` uses :data:`DEFAULT_MIN_CONFIDENCE`.
    max_iter, learning_rate, max_leaf_nodes, min_samples_leaf, l2_regularization :
        Passed to :class:`sklearn.ensemble.HistGradientBoostingClassifier`.
    random_state : int

    Attributes
    ----------
    classes_ : ndarray
        The labels seen in ``fit`` (without ``"unclassified"``), in the column order of
        :meth:`predict_proba`.
    ensemble_ : TreeEnsemble
        The fitted trees as arrays; :meth:`predict_proba` evaluates them (no scikit-learn
        needed after fitting), :meth:`save` stores them.

    Notes
    -----
    ``fit`` ignores rows labelled ``"unclassified"``. Missing features (NaN) are allowed in
    ``fit`` and ``predict`` as in scikit-learn's histogram boosting: each split sends them to
    the side learnt in training (or to the larger side when training had none). Infinite
    values are refused. :func:`~spermtrack.classify.classify` reports tracks without usable
    features as ``"unclassified"`` with NaN probabilities rather than asking the model.
    """

    def __init__(self, features: list[str] | None = None, min_confidence: float = 0.0, max_iter: int = 200,
                 learning_rate: float = 0.1, max_leaf_nodes: int = 15, min_samples_leaf: int = 20,
                 l2_regularization: float = 1e-3, random_state: int = 0):
        self.features = features
        self.min_confidence = min_confidence
        self.max_iter = max_iter
        self.learning_rate = learning_rate
        self.max_leaf_nodes = max_leaf_nodes
        self.min_samples_leaf = min_samples_leaf
        self.l2_regularization = l2_regularization
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = True
        return tags

    def _more_tags(self):  # pragma: no cover - scikit-learn < 1.6
        return {"allow_nan": True}

    def _select(self, X):
        if isinstance(X, pd.DataFrame):
            wanted = self.features if self.features is not None else CLASSIFIER_FEATURES
            if self.features is not None or set(CLASSIFIER_FEATURES) <= set(X.columns):
                missing = [c for c in wanted if c not in X.columns]
                if missing:
                    raise KeyError(f"feature columns missing: {missing}")
                return X[list(wanted)]
        return X

    def fit(self, X, y) -> "PathModeClassifier":
        """Fit on a feature table ``X`` (DataFrame with the feature columns, or an array) and labels ``y``."""
        from sklearn.ensemble import HistGradientBoostingClassifier
        from sklearn.utils.multiclass import check_classification_targets
        from threadpoolctl import threadpool_limits

        from sklearn.utils.validation import column_or_1d

        if y is None:
            raise ValueError(f"{type(self).__name__} requires y to be passed, but the target y is None")
        A = _validate(self, self._select(X), reset=True)
        y = column_or_1d(y, warn=True)
        if len(y) != len(A):
            raise ValueError(f"y must be one label per row of X ({len(A)}), got {len(y)} labels")
        check_classification_targets(y)
        use = y.astype(object) != UNCLASSIFIED
        if not use.any():
            raise ValueError("no usable training rows (all labels unclassified)")
        if len(np.unique(y[use])) < 2:
            raise ValueError(f"needs at least 2 classes to fit, got only one class: {np.unique(y[use]).tolist()}")
        model = HistGradientBoostingClassifier(
            max_iter=self.max_iter, learning_rate=self.learning_rate, max_leaf_nodes=self.max_leaf_nodes,
            min_samples_leaf=self.min_samples_leaf, l2_regularization=self.l2_regularization,
            random_state=self.random_state)
        with threadpool_limits(1):  # small problem: one thread beats oversubscribed OpenMP
            model.fit(A[use], y[use])
        self.classes_ = model.classes_
        self.n_training_rows_ = int(use.sum())
        self.n_iter_ = int(model.n_iter_)
        self.ensemble_ = TreeEnsemble.from_sklearn(model, {"n_features": int(A.shape[1])})
        return self

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities ``(n, n_classes)`` in the order of ``classes_``."""
        from sklearn.utils.validation import check_is_fitted

        check_is_fitted(self, "ensemble_")
        A = _validate(self, self._select(X), reset=False)
        return self.ensemble_.predict_proba(A)

    def predict(self, X) -> np.ndarray:
        """Most probable class per row, or ``"unclassified"`` where its probability is below ``min_confidence``."""
        p = self.predict_proba(X)
        best = np.argmax(p, axis=1)
        labels = self.classes_[best]
        abstain = ~(p[np.arange(len(p)), best] >= self.min_confidence)
        if abstain.any():
            labels = labels.astype(object)
            labels[abstain] = UNCLASSIFIED
        return labels

    # ------------------------------------------------------------------ storage
    def save(self, path: str | Path, training_sha256: str | None = None) -> Path:
        """Store the fitted model as a :class:`TreeEnsemble` file (arrays + JSON header, no pickle).

        ``training_sha256`` (see :func:`~spermtrack.classify.forest.file_sha256`) records which
        training table it was fitted on.
        """
        from sklearn.utils.validation import check_is_fitted

        check_is_fitted(self, "ensemble_")
        classes = self.classes_.tolist()
        if not all(isinstance(c, str) for c in classes):
            raise TypeError("only string class labels can be stored")
        names = getattr(self, "feature_names_in_", None)
        ens = self.ensemble_
        ens.meta = {"n_features": int(self.n_features_in_), "classes": classes,
                    "feature_names": None if names is None else [str(c) for c in names],
                    "params": {**{k: getattr(self, k) for k in _PARAMS}, "features": self.features},
                    "n_training_rows": int(self.n_training_rows_), "training_sha256": training_sha256}
        return ens.save(path)

    @classmethod
    def load(cls, path: str | Path) -> "PathModeClassifier":
        """A classifier from a file written by :meth:`save` (content hash verified)."""
        ens = TreeEnsemble.load(path)
        m = ens.meta
        try:
            clf = cls(**m["params"])
            clf.classes_ = np.asarray(m["classes"], dtype=object)
            clf.n_features_in_ = int(m["n_features"])
            if m.get("feature_names") is not None:
                clf.feature_names_in_ = np.asarray(m["feature_names"], dtype=object)
            clf.n_training_rows_ = int(m["n_training_rows"])
            clf.n_iter_ = int(ens.roots.shape[0])
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{path}: model header lacks or garbles {exc}") from exc
        if ens.roots.shape[1] != (1 if len(clf.classes_) == 2 else len(clf.classes_)):
            raise ModelFileError(f"{path}: {ens.roots.shape[1]} trees per iteration for {len(clf.classes_)} classes")
        clf.ensemble_ = ens
        return clf


def training_table_path() -> Path:
    """Path of the bundled training feature table."""
    return Path(str(resources.files("spermtrack") / "data" / TRAINING_TABLE))


def bundled_model_path() -> Path:
    """Path of the bundled fitted model."""
    return Path(str(resources.files("spermtrack") / "data" / MODEL_FILE))


def cache_dir() -> Path:
    """Where refitted models are kept: ``$SPERMTRACK_CACHE``, else ``$XDG_CACHE_HOME/spermtrack`` or ``~/.cache/spermtrack``."""
    if os.environ.get("SPERMTRACK_CACHE"):
        return Path(os.environ["SPERMTRACK_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "spermtrack"


def load_training_table(path: str | Path | None = None) -> pd.DataFrame:
    """The training feature table (default: the bundled one); needs the feature and ``label`` columns."""
    path = Path(path) if path is not None else training_table_path()
    if not path.is_file():
        raise FileNotFoundError(f"{path}: mode training table not found; make it with "
                                "`python -m spermtrack.classify.train`")
    table = pd.read_csv(path, comment="#")
    missing = [c for c in [*CLASSIFIER_FEATURES, "label"] if c not in table.columns]
    if missing:
        raise ValueError(f"{path}: training table lacks columns {missing}")
    return table


def fit_training_table(path: str | Path | None = None) -> PathModeClassifier:
    """A classifier fitted on a training table (default: the bundled one), default parameters."""
    table = load_training_table(path)
    return PathModeClassifier(min_confidence=DEFAULT_MIN_CONFIDENCE).fit(table, table["label"])


def _stored(path: Path, training_sha256: str) -> PathModeClassifier | None:
    if not path.is_file():
        return None
    try:
        clf = PathModeClassifier.load(path)
    except ModelFileError as exc:
        warnings.warn(f"{exc}; refitting the path-mode classifier", stacklevel=3)
        return None  # refitted below and rewritten
    return clf if clf.ensemble_.meta.get("training_sha256") == training_sha256 else None


@lru_cache(maxsize=4)
def _default(path: str | None, training_sha256: str) -> PathModeClassifier:
    table = Path(path) if path is not None else training_table_path()
    cached = cache_dir() / f"mode_classifier-{training_sha256.split(':')[-1][:16]}.npz"
    candidates = ([bundled_model_path()] if path is None else []) + [cached]
    for candidate in candidates:
        clf = _stored(candidate, training_sha256)
        if clf is not None:
            return clf
    clf = fit_training_table(table)
    try:  # keep the refit for the next process; a read-only home only costs the refit again
        cached.parent.mkdir(parents=True, exist_ok=True)
        clf.save(cached, training_sha256)
    except OSError:
        pass
    return clf


def default_classifier(path: str | Path | None = None,
                       min_confidence: float = DEFAULT_MIN_CONFIDENCE) -> PathModeClassifier:
    """The classifier of the bundled (or given) training table, ready at once.

    Uses the bundled fitted model (or one in :func:`cache_dir`) whose recorded training-table
    hash equals the table's; otherwise fits on the table (about 1.5 s) and caches the result
    on disk and in memory. The same object is returned for the same table and threshold.
    """
    table = Path(path) if path is not None else training_table_path()
    if not table.is_file():
        load_training_table(table)  # raises the documented FileNotFoundError
    st = table.stat()
    clf = _default(None if path is None else str(path), _table_hash(str(table), st.st_mtime_ns, st.st_size))
    return _with_threshold(clf, float(min_confidence))


@lru_cache(maxsize=16)
def _table_hash(path: str, mtime_ns: int, size: int) -> str:
    """sha256 of a training table, read again only when its modification time or size changes."""
    return file_sha256(path)


@lru_cache(maxsize=8)
def _with_threshold(clf: PathModeClassifier, min_confidence: float) -> PathModeClassifier:
    if clf.min_confidence == min_confidence:
        return clf
    from copy import copy

    out = copy(clf)
    out.min_confidence = min_confidence
    return out
