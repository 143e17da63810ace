"""The vectorised (fast) analysis gives the values the earlier code gave, column by column.

The reference table ``tests/data/fast_equivalence_reference.parquet`` was written by the code
before the speed work (issue 16, item 1) from the mixed population of
``tests/_equivalence_helpers.py`` (full orientation with and without a known beat frequency,
e3 only, positions only; NaN rows, short tracks, a planar beat, a fast rotator, repeating and
non-repeating sample phases). Text, integer and boolean columns must be equal exactly, float
columns to 1e-9 relative (NaN and inf in the same places).
"""
import numpy as np
import pandas as pd

from _equivalence_helpers import REFERENCE, analyze_all

RTOL = 1e-9


def test_analyze_matches_the_reference_column_by_column():
    ref = pd.read_parquet(REFERENCE)
    new = analyze_all()
    assert list(new.columns) == list(ref.columns)
    assert len(new) == len(ref) == 17
    assert (ref["status"] == "ok").sum() >= 6  # the reference analyses real tracks, not only failures
    bad = []
    for c in ref.columns:
        a, b = ref[c], new[c]
        if pd.api.types.is_float_dtype(a):
            x, y = a.to_numpy(float), b.to_numpy(float)
            same_special = (np.isnan(x) == np.isnan(y)).all() and (np.isinf(x) == np.isinf(y)).all()
            fin = np.isfinite(x) & np.isfinite(y)
            close = np.abs(x[fin] - y[fin]) <= RTOL * np.maximum(np.abs(x[fin]), 1e-12)
            if not (same_special and close.all() and (x[np.isinf(x)] == y[np.isinf(x)]).all()):
                worst = np.max(np.abs(x[fin] - y[fin]) / np.maximum(np.abs(x[fin]), 1e-12), initial=0.0)
                bad.append(f"{c}: max relative difference {worst:.3g}, NaN/inf places same: {same_special}")
        elif not a.astype(object).equals(b.astype(object)):
            bad.append(f"{c}: {a[a != b].tolist()[:2]} -> {b[a != b].tolist()[:2]}")
    assert not bad, "\n".join(bad)
