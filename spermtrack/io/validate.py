"""Validation report for track tables."""
from __future__ import annotations

import numpy as np

from ..problems import Problem
from ..schema import required_columns
from ..tracks import Tracks


def validate(tracks: Tracks) -> list[Problem]:
    """Schema and data problems of a track table, each with track, rows and reason."""
    df = tracks.data
    src = tracks.meta.get("source_file")
    problems = list(tracks.problems)
    for col in required_columns():
        if col not in df.columns:
            problems.append(Problem("missing_column", f"required column {col!r} is missing", file=src, column=col))
    if "t" in df.columns:
        for tid, g in tracks:
            dt = np.diff(g["t"].to_numpy(float))
            bad = np.nonzero(~(dt > 0))[0]
            if len(bad):
                problems.append(Problem.for_rows("non_increasing_time", "time is not strictly increasing", g.index[bad + 1], file=src, track_id=tid, column="t"))
    return problems
