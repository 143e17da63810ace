"""A mixed population for the speed-equivalence test (tests/test_fast_equivalence.py).

Several track tables, each a different input kind: full orientation (quaternions) with the
beat frequency in the sidecar, full orientation without it (estimated per track), the head
axis e3 only, and positions only. Within them: tracks of different lengths (batches of
different sizes), a track with NaN rows, a track too short to analyse, a planar beat (no
rotation), a fast rotator, and sampling rates giving repeating sample phases (10 and 4.5
samples per beat) and non-repeating ones (13.7); and 8 equal-length noisy copies of one swimmer (one batch). The reference values of
:func:`spermtrack.analysis.analyze` on these tables are stored in
``tests/data/fast_equivalence_reference.parquet`` (``python tests/_equivalence_helpers.py``
rewrites it; do so only for a deliberate change of the results).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from spermtrack import Tracks

from _observables_helpers import Screw

REFERENCE = Path(__file__).parent / "data" / "fast_equivalence_reference.parquet"


def _frames(spec, fps, orientation, prefix):
    out = []
    for k, (theta, n_frames, noise, extra) in enumerate(spec):
        sc = Screw(theta_deg=theta, n=(0.3 + 0.1 * k, -0.2, 0.93), v=3.0 + 0.5 * k)
        rng = np.random.default_rng(100 + k)
        df = sc.table(fps=fps, beats=(n_frames - 1) * sc.beat_hz / fps, track_id=f"{prefix}{k}",
                      noise_pos=noise, noise_orient_deg=10 * noise, rng=rng, orientation=orientation)
        if extra == "nan":
            df.loc[df.index[len(df) // 3:len(df) // 3 + 4], ["x", "y"]] = np.nan
        out.append(df)
    return out


def mixed_tables() -> dict[str, Tracks]:
    """The population: name -> Tracks."""
    units = {"length": "um", "time": "s"}
    full = [(25, 1500, 0.2, None), (40, 1500, 0.3, "nan"), (150, 800, 0.2, None), (0, 800, 0.2, None),
            (-30, 800, 0.1, None), (25, 400, 0.2, None), (40, 12, 0.2, None)]
    est = [(25, 1200, 0.2, None), (-40, 1200, 0.2, None), (60, 600, 0.1, None)]
    e3 = [(25, 1000, 0.2, None), (40, 1000, 0.2, None), (-60, 500, 0.2, "nan"), (30, 10, 0.2, None)]
    pos = [(25, 900, 0.2, None), (40, 900, 0.2, None), (-20, 300, 0.2, None)]
    from test_observables_bench import make_population

    return {
        "equal_length": make_population(8, n_frames=600, seed=3),
        "quaternion": Tracks(pd.concat(_frames(full, 100.0, "full", "q"), ignore_index=True),
                             {"fps": 100.0, "beat_frequency_hz": 10.0, "units": units}),
        "estimated_beat": Tracks(pd.concat(_frames(est, 137.0, "full", "f"), ignore_index=True),
                                 {"fps": 137.0, "units": units}),
        "e3": Tracks(pd.concat(_frames(e3, 45.0, "e3", "e"), ignore_index=True),
                     {"fps": 45.0, "beat_frequency_hz": 10.0, "units": units}),
        "positions": Tracks(pd.concat(_frames(pos, 100.0, "none", "p"), ignore_index=True),
                            {"fps": 100.0, "beat_frequency_hz": 10.0, "units": units}),
    }


def analyze_all() -> pd.DataFrame:
    """``analyze`` of every table (one process), stacked with a ``table`` column."""
    from spermtrack.analysis import analyze

    parts = []
    for name, tracks in mixed_tables().items():
        t = analyze(tracks)
        t.insert(0, "table", name)
        parts.append(t)
    return pd.concat(parts, ignore_index=True)


if __name__ == "__main__":
    ref = analyze_all()
    ref.to_parquet(REFERENCE, index=False)
    print(f"{REFERENCE}: {ref.shape}")
