"""The vectorised (fast) analysis gives the values the earlier code gave, column by column.

The reference table ``tests/data/fast_equivalence_reference.parquet`` was written by the code
before the speed work (issue 16, item 1) from the mixed population of
``tests/_equivalence_helpers.py`` (full orientation with and without a known beat frequency,
e3 only, positions only; NaN rows, short tracks, a planar beat, a fast rotator, repeating and
non-repeating sample phases; one batch of 8 equal-length tracks). Text, integer and boolean columns must be equal exactly, float
columns to 1e-9 relative (NaN and inf in the same places), except the columns that come from
the Gauss-Newton refinement of the precession axis (:func:`spermtrack.observables.phase.refine`):
its Jacobian is a forward difference with steps of 1e-6, so round-off of 1e-16 in the residuals
is 1e-10 in the Jacobian, and those columns are defined only to a few 1e-9 relative. Measured on
the earlier code itself: moving every input coordinate by one unit in the last place (24 tracks
x 2,000 frames) changed gamma_deg by up to 4.9e-9 relative, cov_psi1_psi2 by 2.2e-9, the
precession axis by 6e-11 and the standard errors by up to 4e-10. Those columns get 2e-8.

The standard errors are calibrated by the error model; the test uses the one the reference was
written with (``tests/data/fast_equivalence_error_model.json``), so a refitted shipped model
does not count as a change of the analysis.
"""
from pathlib import Path

import numpy as np
import pandas as pd

from _equivalence_helpers import REFERENCE, analyze_all

REFERENCE_ERROR_MODEL = Path(__file__).parent / "data" / "fast_equivalence_error_model.json"
RTOL = 1e-9
#: Columns downstream of the finite-difference refinement, and their tolerance (see above).
REFINED = {"nx", "ny", "nz", "gamma_deg", "gamma_deg_se", "cov_psi1_psi2", "cov_psi1_psi3", "cov_psi2_psi3"}
RTOL_REFINED = 2e-8


def test_analyze_matches_the_reference_column_by_column(monkeypatch):
    from spermtrack.observables import error_model

    monkeypatch.setattr(error_model, "_DEFAULT", error_model.load_error_model(REFERENCE_ERROR_MODEL))
    ref = pd.read_parquet(REFERENCE)
    new = analyze_all()
    # columns added since the reference was written (the path torsion of the average path)
    assert [c for c in new.columns if c not in ref.columns] == ["path_torsion", "path_torsion_se"]
    assert [c for c in new.columns if c in ref.columns] == list(ref.columns)
    assert len(new) == len(ref) == 25
    assert (ref["status"] == "ok").sum() >= 6  # the reference analyses real tracks, not only failures
    bad = []
    for c in ref.columns:
        a, b = ref[c], new[c]
        if pd.api.types.is_float_dtype(a):
            x, y = a.to_numpy(float), b.to_numpy(float)
            same_special = (np.isnan(x) == np.isnan(y)).all() and (np.isinf(x) == np.isinf(y)).all()
            fin = np.isfinite(x) & np.isfinite(y)
            rtol = RTOL_REFINED if (c in REFINED or c.endswith(("_se", "_lo", "_hi"))) else RTOL
            close = np.abs(x[fin] - y[fin]) <= rtol * np.maximum(np.abs(x[fin]), 1e-12)
            if not (same_special and close.all() and (x[np.isinf(x)] == y[np.isinf(x)]).all()):
                worst = np.max(np.abs(x[fin] - y[fin]) / np.maximum(np.abs(x[fin]), 1e-12), initial=0.0)
                bad.append(f"{c}: max relative difference {worst:.3g}, NaN/inf places same: {same_special}")
        elif not a.astype(object).equals(b.astype(object)):
            bad.append(f"{c}: {a[a != b].tolist()[:2]} -> {b[a != b].tolist()[:2]}")
    assert not bad, "\n".join(bad)
