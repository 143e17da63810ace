"""A fitted gradient-boosted tree ensemble as plain arrays: stored without pickle, evaluated with numpy.

:class:`TreeEnsemble` holds the trees of a fitted
:class:`sklearn.ensemble.HistGradientBoostingClassifier` as flat node arrays (feature,
threshold, children, leaf values). That is the whole model: :meth:`TreeEnsemble.predict_proba`
reproduces scikit-learn's probabilities (to rounding) without importing scikit-learn, and
:meth:`TreeEnsemble.save` / :meth:`TreeEnsemble.load` write and read a ``.npz`` file of
numeric arrays plus a JSON header (``allow_pickle=False``: loading never runs code). A sha256
content hash over the header and every array is stored in the file and verified on load, so a
modified or truncated model is refused with the file named.
"""
from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Version of the ``.npz`` layout; files of another version are refused.
FORMAT_VERSION = 1
_ARRAYS = ("feature", "threshold", "missing_left", "left", "right", "is_leaf", "value", "roots", "baseline")
#: Rows evaluated together (bounds the (rows x trees) work arrays to a few MB).
ROW_CHUNK = 2048


class ModelFileError(ValueError):
    """A stored model that cannot be used (unreadable, wrong version, hash mismatch)."""


@dataclass
class TreeEnsemble:
    """Flat arrays of a boosted tree ensemble (one tree per iteration and class).

    Node arrays (all trees concatenated; child indices are global): ``feature`` (input column),
    ``threshold`` (go left when ``x <= threshold``), ``missing_left`` (where NaN goes),
    ``left``/``right``, ``is_leaf``, ``value`` (leaf contribution to the raw score, learning
    rate included). ``roots`` is ``(n_iterations, n_trees_per_iteration)``; ``baseline`` the
    raw score before the first tree. ``meta`` carries JSON-safe facts (classes, feature
    names, parameters, training-table hash).
    """

    feature: np.ndarray
    threshold: np.ndarray
    missing_left: np.ndarray
    left: np.ndarray
    right: np.ndarray
    is_leaf: np.ndarray
    value: np.ndarray
    roots: np.ndarray
    baseline: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_sklearn(cls, model, meta: dict | None = None) -> "TreeEnsemble":
        """Export a fitted ``HistGradientBoostingClassifier`` (numeric features only)."""
        parts, roots, offset = [], [], 0
        for iteration in model._predictors:
            row = []
            for pred in iteration:
                nodes = pred.nodes
                if np.any(nodes["is_categorical"]):
                    raise ValueError("categorical splits are not supported by TreeEnsemble")
                parts.append(nodes)
                row.append(offset)
                offset += len(nodes)
            roots.append(row)
        nodes = np.concatenate(parts)
        starts = np.repeat([r for row in roots for r in row], [len(p) for p in parts])
        leaf = nodes["is_leaf"].astype(bool)
        left = np.where(leaf, -1, nodes["left"].astype(np.int64) + starts).astype(np.int32)
        right = np.where(leaf, -1, nodes["right"].astype(np.int64) + starts).astype(np.int32)
        return cls(feature=np.where(leaf, 0, nodes["feature_idx"]).astype(np.int32),
                   threshold=np.where(leaf, 0.0, nodes["num_threshold"]).astype(float),
                   missing_left=nodes["missing_go_to_left"].astype(bool), left=left, right=right,
                   is_leaf=leaf, value=np.where(leaf, nodes["value"], 0.0).astype(float),
                   roots=np.asarray(roots, dtype=np.int32),
                   baseline=np.asarray(model._baseline_prediction, float).ravel(),
                   meta=dict(meta or {}))

    # ------------------------------------------------------------------ evaluation
    @property
    def n_features(self) -> int:
        return int(self.meta.get("n_features", int(self.feature.max()) + 1))

    def raw_score(self, X: np.ndarray) -> np.ndarray:
        """Raw (log-odds) scores ``(n, n_trees_per_iteration)`` of the rows of ``X``."""
        X = np.asarray(X, float)
        n_iter, k = self.roots.shape
        out = np.empty((len(X), k))
        for c0 in range(0, len(X), ROW_CHUNK):
            out[c0:c0 + ROW_CHUNK] = self._raw_chunk(X[c0:c0 + ROW_CHUNK])
        return out

    def _raw_chunk(self, X: np.ndarray) -> np.ndarray:
        n_iter, k = self.roots.shape
        n = len(X)
        # one walker per (row, tree); walkers that reached a leaf drop out of the loop
        row = np.repeat(np.arange(n), n_iter * k)
        node = np.tile(self.roots.ravel(), n)
        active = np.flatnonzero(~self.is_leaf[node])
        while active.size:
            nd = node[active]
            x = X[row[active], self.feature[nd]]
            go_left = np.where(np.isnan(x), self.missing_left[nd], x <= self.threshold[nd])
            nd = np.where(go_left, self.left[nd], self.right[nd])
            node[active] = nd
            active = active[~self.is_leaf[nd]]
        leaves = self.value[node].reshape(n, n_iter, k)
        return self.baseline + leaves.sum(axis=1)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Class probabilities ``(n, n_classes)`` (softmax of the raw scores; logistic for two classes)."""
        raw = self.raw_score(X)
        if raw.shape[1] == 1:
            p = 1.0 / (1.0 + np.exp(-raw[:, 0]))
            return np.column_stack([1.0 - p, p])
        raw = raw - raw.max(axis=1, keepdims=True)
        e = np.exp(raw)
        return e / e.sum(axis=1, keepdims=True)

    # ------------------------------------------------------------------ storage
    def _arrays(self) -> dict[str, np.ndarray]:
        return {name: np.ascontiguousarray(getattr(self, name)) for name in _ARRAYS}

    def content_hash(self) -> str:
        """``"sha256:..."`` over the header (without the hash) and every array's dtype, shape and bytes."""
        h = hashlib.sha256()
        meta = {k: v for k, v in self.meta.items() if k != "content_hash"}
        h.update(json.dumps(meta, sort_keys=True).encode())
        for name, a in self._arrays().items():
            h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
            h.update(a.tobytes())
        return "sha256:" + h.hexdigest()

    def save(self, path: str | Path) -> Path:
        """Write the ensemble as a compressed ``.npz`` (numbers and a JSON header; no pickle)."""
        path = Path(path)
        meta = {**self.meta, "format_version": FORMAT_VERSION}
        self.meta = meta
        meta["content_hash"] = self.content_hash()
        header = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
        buf = io.BytesIO()
        arrays: dict[str, Any] = {"header": header, **self._arrays()}
        np.savez_compressed(buf, **arrays)  # numeric arrays only: nothing is pickled
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_bytes(buf.getvalue())
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path, verify: bool = True) -> "TreeEnsemble":
        """Read a file written by :meth:`save`; the content hash is checked unless ``verify=False``.

        Raises
        ------
        ModelFileError
            Unreadable file, missing arrays, another format version, or a hash mismatch (the
            message names the file).
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {name: f[name] for name in ("header", *_ARRAYS)}
            meta = json.loads(arrays.pop("header").tobytes().decode())
        except (OSError, KeyError, ValueError, UnicodeDecodeError) as exc:
            raise ModelFileError(f"{path}: not a spermtrack tree-ensemble file ({exc})") from exc
        if meta.get("format_version") != FORMAT_VERSION:
            raise ModelFileError(f"{path}: model format version {meta.get('format_version')!r}, "
                                 f"this spermtrack reads {FORMAT_VERSION}")
        ens = cls(**arrays, meta=meta)
        if verify and meta.get("content_hash") != ens.content_hash():
            raise ModelFileError(f"{path}: content hash mismatch: the model was modified after it was written")
        n = len(ens.feature)
        if n == 0 or any(len(getattr(ens, a)) != n for a in _ARRAYS[:7]) or ens.roots.ndim != 2 \
                or ens.roots.min() < 0 or ens.roots.max() >= n:
            raise ModelFileError(f"{path}: inconsistent node arrays")
        inner = np.flatnonzero(~ens.is_leaf)
        # children come after their parent (as scikit-learn grows trees): every walk ends at a leaf
        if inner.size and (np.any(ens.left[inner] <= inner) or np.any(ens.right[inner] <= inner)
                           or max(ens.left[inner].max(), ens.right[inner].max()) >= n):
            raise ModelFileError(f"{path}: child index out of range")
        if np.any(ens.feature < 0) or (inner.size and ens.feature[inner].max() >= ens.n_features):
            raise ModelFileError(f"{path}: feature index out of range")
        return ens


def file_sha256(path: str | Path) -> str:
    """``"sha256:..."`` of a file's bytes (identifies a training table)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return "sha256:" + h.hexdigest()
