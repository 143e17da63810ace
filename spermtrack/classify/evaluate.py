"""Held-out evaluation of the path-mode classifier against the rule labels.

The held-out grid is the staggered grid (:func:`grid_points` with ``offset=True``): every
point lies between training points. Each point is simulated once, labelled by the rules on a
clean long track, and classified on

* ``clean``: a clean track at 100 fps, 10 Hz beat, random viewing rotation and position, as long
  as the labelling track;
* ``noisy``: sigma_pos = 0.2 um, 50 fps, 10 Hz beat, 45 um flagellum, three orientation periods
  (at least 60 beats, at most 1600 beats).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from .features import path_features
from .library import Point, _tracks, label_beats, label_point, simulate_point
from .model import PathModeClassifier
from .rules import MODES, UNCLASSIFIED

CONDITIONS = {
    "clean": dict(noise_um=0.0, fps=100.0, beat_hz=10.0, length_um=45.0),
    "noisy": dict(noise_um=0.2, fps=50.0, beat_hz=10.0, length_um=45.0),
}


def condition_beats(exact: dict, name: str) -> float:
    """Track duration of an evaluation condition, in beats."""
    if name == "clean":
        return label_beats(exact)
    rot = exact.get("dT_rot_beats", math.inf)
    rot = math.inf if rot is None or not np.isfinite(rot) else float(rot)
    return float(np.clip(3 * rot, 60, 1600))


def evaluation_rows(point: Point, seed: int) -> list[dict]:
    """Features of the evaluation tracks of one point (one row per condition)."""
    res = simulate_point(point)
    label, _ = label_point(res)
    rng = np.random.default_rng(seed)
    rows = []
    for name, c in CONDITIONS.items():
        beats = condition_beats(res.exact, name)
        df, meta = res.track_table(fps=c["fps"], duration_s=beats / c["beat_hz"], length_um=c["length_um"],
                                   beat_hz=c["beat_hz"], track_id=name, R0=Rotation.random(rng=rng),
                                   x0=rng.uniform(-200, 200, 3), noise_pos=c["noise_um"],
                                   seed=int(rng.integers(2**31)))
        f = path_features(_tracks(df, meta)).iloc[0].to_dict()
        rows.append({"point": point.name, "model": point.model, "k": point.k, "asymmetry": point.asymmetry,
                     "out_of_plane": point.out_of_plane, "condition": name, "label": label, "beats": beats, **f})
    return rows


def _rows_star(args):
    return evaluation_rows(*args)


def evaluation_table(points, workers: int = 1, seed: int = 1000) -> pd.DataFrame:
    """Evaluation features of every point (see module docstring)."""
    jobs = [(p, seed + i) for i, p in enumerate(points)]
    from ..parallel import map_tasks

    return pd.DataFrame([r for rs in map_tasks(_rows_star, jobs, n_jobs=workers) for r in rs])


def confusion(table: pd.DataFrame, clf: PathModeClassifier) -> dict[str, pd.DataFrame]:
    """Confusion matrices (rows: rule label, columns: classifier) per condition, plus accuracy.

    Returns ``{condition: DataFrame}``; ``DataFrame.attrs["accuracy"]`` is the fraction of
    tracks (with a rule label) on which the classifier agrees ("unclassified" counts as wrong).
    """
    out: dict[str, pd.DataFrame] = {}
    cols = MODES + [UNCLASSIFIED]
    for name, g in table.groupby("condition", sort=False):
        g = g[g["label"].isin(MODES)]
        pred = clf.predict(g)
        cm = pd.crosstab(pd.Categorical(g["label"], MODES), pd.Categorical(pred, cols), dropna=False)
        cm.index.name, cm.columns.name = "rule", "classifier"
        cm.attrs["accuracy"] = float(np.mean(pred == g["label"].to_numpy())) if len(g) else np.nan
        cm.attrs["n"] = int(len(g))
        out[str(name)] = cm
    return out
