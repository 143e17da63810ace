"""Stable machine-readable codes for the prose statuses of every result table.

Each status column (``status``, ``mode_status``, ``casa_status``, ``lut_status``, ...) says in
words what happened to a track; :func:`status_code` turns that text into one of :data:`CODES`,
so programs can filter on it. A status listing several reasons (``"a; b"``) gets the code of the
first one that is not ``ok``; text no rule knows becomes ``"other"``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import re


#: code -> what it means (the rules below map the prose onto these).
if TYPE_CHECKING:  # loaded on first use: `spermtrack --help` must not pay for them
    import pandas as pd


CODES: dict[str, str] = {
    "ok": "computed; the status may still carry a note after 'ok;'",
    "too_short": "too few samples or whole beats in the track (or window)",
    "non_finite_position": "non-finite time or position samples",
    "missing_orientation": "orientation missing or invalid at some samples",
    "time_not_increasing": "times not strictly increasing",
    "uneven_sampling": "gaps or uneven sampling",
    "no_beat_frequency": "no beat frequency given or found",
    "undersampled": "too few samples per beat",
    "no_z": "2D track: 3D values not computed",
    "not_computed": "this part was not computed (the reason follows)",
    "weak_evidence": "classification below the confidence threshold",
    "undecided": "asymmetry inference cannot decide",
    "off_table": "no waveform of this family fits the observables",
    "observables_failed": "the observables this result needs have a status",
    "failed": "the computation failed (error text follows)",
    "not_graded": "not graded (e.g. immotile or drifting cell)",
    "ambiguous": "two comparable answers (e.g. two spectral peaks of similar height)",
    "band_edge": "the estimate lies at the edge of the search band",
    "no_signal": "no usable signal (e.g. no beat in the centreline)",
    "other": "a status no rule knows (read the prose)",
}

_RULES: list[tuple[str, str]] = [
    (r"^ok\b", "ok"),
    (r"^too short|^too few (samples|beats)(?! per beat)", "too_short"),
    (r"^non-finite", "non_finite_position"),
    (r"^missing or invalid orientation|^no orientation", "missing_orientation"),
    (r"^time not strictly increasing", "time_not_increasing"),
    (r"^gaps or uneven sampling", "uneven_sampling"),
    (r"^no beat frequency", "no_beat_frequency"),
    (r"^too few samples per beat", "undersampled"),
    (r"^no z\b", "no_z"),
    (r"^not computed", "not_computed"),
    (r"^weak evidence", "weak_evidence"),
    (r"^cannot decide", "undecided"),
    (r"^off the table", "off_table"),
    (r"^observables:", "observables_failed"),
    (r"^failed|^error|^[A-Z][A-Za-z]*Error\b", "failed"),
    (r"^track \(\d+ samples?\) is not longer than", "too_short"),
    (r"not graded|^immotile|^drifting", "not_graded"),
    (r"^ambiguous", "ambiguous"),
    (r"^band[ _]edge", "band_edge"),
    (r"^no[ _]signal", "no_signal"),
]
_COMPILED = [(re.compile(p, re.IGNORECASE), c) for p, c in _RULES]


def status_code(status: object) -> str:
    """The code of one prose status (``"ok"``, ``"too_short"``, ..., ``"other"``); empty -> ``"other"``."""
    if status is None or (isinstance(status, float) and status != status):
        return "other"
    parts = [p.strip() for p in str(status).split(";") if p.strip()]
    if not parts:
        return "other"
    if parts[0].lower().startswith("ok"):
        return "ok"
    first = re.sub(r"^(3D|2D):\s*", "", parts[0])  # CASA: per projection
    for pattern, code in _COMPILED:
        if pattern.search(first):
            return code
    return "other"


def add_status_codes(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with a ``<name>_code`` column for every ``*status`` column (``status`` -> ``status_code``).

    The code columns are appended at the end (in the order of their status columns), so the
    column order of the table they are added to is unchanged.
    """
    cols = [c for c in df.columns if str(c).endswith("status") and f"{c}_code" not in df.columns]
    out = df.assign(**{f"{c}_code": [status_code(v) for v in df[c]] for c in cols})
    out.attrs = dict(df.attrs)
    return out
