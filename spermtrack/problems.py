"""One record type for every problem found in input data or per-track analysis.

Importers, validation and the per-track analyses all report problems as
:class:`Problem` records, so that nothing is dropped silently and the CLI can
print them uniformly (file, track, rows, reason).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Iterable, Literal

import pandas as pd

Severity = Literal["error", "warning", "info"]


def format_rows(rows: Iterable[int]) -> str:
    """Compact 1-based-free row description: ``"3-7,10"`` from ``[3,4,5,6,7,10]``."""
    rows = sorted(set(int(r) for r in rows))
    if not rows:
        return ""
    parts, start, prev = [], rows[0], rows[0]
    for r in rows[1:]:
        if r == prev + 1:
            prev = r
            continue
        parts.append(f"{start}" if start == prev else f"{start}-{prev}")
        start = prev = r
    parts.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ",".join(parts)


@dataclass
class Problem:
    """A problem with input data or with the analysis of one track.

    Attributes
    ----------
    kind : str
        Short machine-readable code, e.g. ``"nan"``, ``"non_increasing_time"``.
    message : str
        Human-readable reason.
    severity : {"error", "warning", "info"}
        ``error``: the rows/track could not be used; ``warning``: used, but repaired or suspect.
    file : str, optional
        Source file.
    track_id : str, optional
        Track concerned (None: the whole file).
    rows : str
        Rows concerned, as 0-based data-row numbers of the source (``"3-7,10"``); empty when n/a.
    n_rows : int
        Number of rows concerned.
    column : str, optional
        Column concerned.
    """

    kind: str
    message: str
    severity: Severity = "error"
    file: str | None = None
    track_id: str | None = None
    rows: str = ""
    n_rows: int = 0
    column: str | None = None
    extra: dict = field(default_factory=dict)

    @classmethod
    def for_rows(cls, kind: str, message: str, rows: Iterable[int], **kw) -> "Problem":
        rows = list(rows)
        return cls(kind=kind, message=message, rows=format_rows(rows), n_rows=len(set(rows)), **kw)

    def to_dict(self) -> dict:
        d = asdict(self)
        if not d["extra"]:
            d.pop("extra")
        return d

    def __str__(self) -> str:
        where = []
        if self.file:
            where.append(self.file)
        if self.track_id is not None:
            where.append(f"track {self.track_id}")
        if self.rows:
            where.append(f"rows {self.rows}")
        if self.column:
            where.append(f"column {self.column}")
        loc = ", ".join(where)
        return f"{self.severity}: {loc + ': ' if loc else ''}{self.message} [{self.kind}]"


def problems_frame(problems: Iterable[Problem]) -> pd.DataFrame:
    """Problems as a DataFrame (columns: severity, kind, file, track_id, rows, n_rows, column, message)."""
    cols = ["severity", "kind", "file", "track_id", "rows", "n_rows", "column", "message"]
    return pd.DataFrame([{c: getattr(p, c) for c in cols} for p in problems], columns=cols)
