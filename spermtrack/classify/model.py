"""The path-mode classifier: a scikit-learn model on the path features, with an abstain option.

The model is never pickled: the package ships the training feature table
(``spermtrack/data/mode_training_features.csv``, made by ``python -m spermtrack.classify.train``)
and :func:`default_classifier` refits on it at first use (about a second, one thread),
caching the result in memory.
"""
from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

from .features import MODEL_FEATURES
from .rules import MODES, UNCLASSIFIED

TRAINING_TABLE = "mode_training_features.csv"
#: Classifier inputs: the dimensionless path features plus the track length in beats (how
#: much a small roll or a few loops can be trusted).
CLASSIFIER_FEATURES = [*MODEL_FEATURES, "n_beats"]


class PathModeClassifier(ClassifierMixin, BaseEstimator):
    """Gradient-boosted trees on the path features, abstaining when the evidence is weak.

    Parameters
    ----------
    features : list of str, optional
        Feature columns used (default :data:`CLASSIFIER_FEATURES`: the path features of
        :data:`spermtrack.classify.MODEL_FEATURES` and ``n_beats``).
    min_confidence : float
        Smallest winning class probability reported as a mode; below it ``predict`` says
        ``"unclassified"``.
    max_iter, learning_rate, max_leaf_nodes, min_samples_leaf, l2_regularization :
        Passed to :class:`sklearn.ensemble.HistGradientBoostingClassifier`.
    random_state : int

    Notes
    -----
    ``fit`` ignores rows whose label is ``"unclassified"`` or whose features are not all
    finite. ``predict`` and ``predict_proba`` accept rows with missing features (NaN), which
    come out ``"unclassified"`` with NaN probabilities.
    """

    def __init__(self, features: list[str] | None = None, min_confidence: float = 0.6, max_iter: int = 200,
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

    def _columns(self) -> list[str]:
        return list(self.features) if self.features is not None else list(CLASSIFIER_FEATURES)

    def _matrix(self, X) -> np.ndarray:
        if isinstance(X, pd.DataFrame):
            missing = [c for c in self._columns() if c not in X.columns]
            if missing:
                raise KeyError(f"feature columns missing: {missing}")
            return X[self._columns()].to_numpy(float)
        return np.asarray(X, float)

    def fit(self, X, y) -> "PathModeClassifier":
        """Fit on a feature table ``X`` (DataFrame with the feature columns) and mode labels ``y``."""
        A = self._matrix(X)
        y = np.asarray(y, dtype=object)
        use = np.isfinite(A).all(axis=1) & np.isin(y, MODES)
        if not use.any():
            raise ValueError("no usable training rows (all labels unclassified or features missing)")
        self.model_ = HistGradientBoostingClassifier(
            max_iter=self.max_iter, learning_rate=self.learning_rate, max_leaf_nodes=self.max_leaf_nodes,
            min_samples_leaf=self.min_samples_leaf, l2_regularization=self.l2_regularization, random_state=self.random_state)
        with threadpool_limits(1):  # small problem: one thread beats oversubscribed OpenMP
            self.model_.fit(A[use], y[use].astype(str))
        self.classes_ = np.array(MODES, dtype=object)
        self.n_features_in_ = A.shape[1]
        self.n_training_rows_ = int(use.sum())
        return self

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities ``(n, 6)`` in the order of :data:`MODES` (NaN rows: missing features)."""
        A = self._matrix(X)
        out = np.full((len(A), len(MODES)), np.nan)
        ok = np.isfinite(A).all(axis=1)
        if ok.any():
            with threadpool_limits(1):
                p = self.model_.predict_proba(A[ok])
            full = np.zeros((ok.sum(), len(MODES)))
            for j, c in enumerate(self.model_.classes_):
                full[:, MODES.index(c)] = p[:, j]
            out[ok] = full
        return out

    def predict(self, X) -> np.ndarray:
        """Most probable mode per row, or ``"unclassified"`` below ``min_confidence`` / without features."""
        p = self.predict_proba(X)
        best = np.where(np.isfinite(p).all(axis=1), np.nanargmax(np.nan_to_num(p, nan=-1.0), axis=1), -1)
        conf = np.where(best >= 0, np.max(np.nan_to_num(p, nan=-1.0), axis=1), np.nan)
        labels = np.array([MODES[b] if b >= 0 else UNCLASSIFIED for b in best], dtype=object)
        labels[~(conf >= self.min_confidence)] = UNCLASSIFIED
        return labels


def training_table_path() -> Path:
    """Path of the bundled training feature table."""
    return Path(str(resources.files("spermtrack") / "data" / TRAINING_TABLE))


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


@lru_cache(maxsize=4)
def _default(path: str | None, min_confidence: float) -> PathModeClassifier:
    table = load_training_table(path)
    return PathModeClassifier(min_confidence=min_confidence).fit(table, table["label"])


def default_classifier(path: str | Path | None = None, min_confidence: float = 0.6) -> PathModeClassifier:
    """The classifier fitted on the bundled (or given) training table, cached in memory."""
    return _default(None if path is None else str(path), float(min_confidence))
