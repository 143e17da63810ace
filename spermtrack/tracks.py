"""The canonical track table (µm, s, body→lab orientation) and its metadata, as one thin object.

A :class:`Tracks` is a tidy :class:`pandas.DataFrame` (one row per track per
sample, columns declared in ``data_schema/tracks.schema.json``) plus the sidecar
metadata dict (``data_schema/meta.schema.json``) and the problems found while
importing it. Lab files and simulations produce the same object.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np
import pandas as pd

from .limits import positive_finite
from .orientation import OrientationKind, orientation_kind, track_axes, track_rotations
from .problems import Problem

POSITION_COLUMNS = ["x", "y", "z"]
#: metadata numbers that must be finite and > 0 when given (``None``: unknown)
POSITIVE_META = ("fps", "beat_frequency_hz", "flagellum_length_um")


def meta_errors(meta: dict) -> dict[str, str]:
    """Metadata keys whose values cannot be used, with the reason (empty when all are usable).

    Checks the numbers of :data:`POSITIVE_META` (finite, > 0, not a string or bool) and that
    ``units`` is an object.
    """
    errors = {}
    for key in POSITIVE_META:
        try:
            positive_finite(meta.get(key), key)
        except ValueError as exc:
            errors[key] = str(exc)
    if "units" in meta and not isinstance(meta["units"], dict):
        errors["units"] = f"units must be an object like {{'length': 'um', 'time': 's'}}, got {meta['units']!r}"
    return errors


def in_track_order(codes: np.ndarray, t: np.ndarray) -> bool:
    """Whether rows with track codes ``codes`` (in id order) and times ``t`` are sorted by track, then time.

    NaN times count as out of order (a sort puts them last in their track).
    """
    dc = np.diff(codes)
    return bool(((dc > 0) | ((dc == 0) & (np.diff(t) >= 0))).all())


def track_row_starts(track_id: pd.Series) -> tuple[np.ndarray, list[str]]:
    """First row of each run of equal ids in ``track_id`` (a table in track order) and those ids.

    From the integer codes of ``pd.factorize``: 4-5 times faster than comparing the ids as
    Python objects (a text column becomes an object array first), 500,000 rows in about 5 ms.
    """
    codes, uniques = pd.factorize(track_id, use_na_sentinel=False)
    if len(codes) == 0:
        return np.zeros(0, dtype=np.intp), []
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    return starts, [str(u) for u in np.asarray(uniques, dtype=object)[codes[starts]]]


@dataclass
class Tracks:
    """Canonical track table + sidecar metadata + import problems.

    Parameters
    ----------
    data : pandas.DataFrame
        Canonical columns (``track_id`` string, ``t`` float, ``x, y[, z]`` float, optional
        ``qw..qz`` or ``e3x..e3z`` [+ ``e1x..e1z``]). Sorted by ``track_id`` then ``t``
        on construction.
    meta : dict
        Sidecar metadata (fps, beat_frequency_hz, flagellum_length_um, units, ...).
    problems : list of Problem
        What the importer could not use or had to repair (never silently dropped).
    centreline : pandas.DataFrame, optional
        Flagellum centreline the track was derived from (SpermQ-MF imports), long form with
        columns ``track_id, t, s, x, y, z`` (``s``: arclength from the head end, um; positions
        in the table's length unit). ``None`` for head-only data. Written next to the table as
        ``<file>.centreline.parquet`` (named in the sidecar's ``centreline_file``).

    Notes
    -----
    Units: positions in ``meta["units"]["length"]`` (``"um"`` by default, ``"L"``
    for dimensionless simulations), time in ``meta["units"]["time"]`` (``"s"`` or
    ``"beat"``).
    """

    data: pd.DataFrame
    meta: dict = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)
    centreline: pd.DataFrame | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        df = self.data
        if "track_id" not in df.columns:
            raise ValueError("a track table needs a 'track_id' column")
        if not (pd.api.types.is_string_dtype(df["track_id"]) and not pd.api.types.is_object_dtype(df["track_id"])):
            df = df.assign(track_id=df["track_id"].astype(str))
        codes = pd.factorize(df["track_id"], sort=True)[0]
        if (codes >= 0).all() and in_track_order(codes, df["t"].to_numpy(float)):
            df = df.reset_index(drop=True)  # already sorted (an import's result): no reordering copy
        else:
            df = df.sort_values(["track_id", "t"], kind="stable").reset_index(drop=True)
        self.data = df
        if not isinstance(self.meta, dict):
            raise TypeError(f"track metadata must be a dict, got {type(self.meta).__name__}")
        bad = meta_errors(self.meta)
        if bad:
            raise ValueError("track metadata: " + "; ".join(bad.values()))
        self.meta = dict(self.meta)
        self.meta.setdefault("units", {"length": "um", "time": "s"})

    # ---- metadata shortcuts -------------------------------------------------
    @property
    def fps(self) -> float | None:
        """Nominal sampling rate (frames per time unit), from the metadata, or None."""
        return self.meta.get("fps")

    @property
    def beat_frequency(self) -> float | None:
        """Beat frequency in Hz (1 per beat for dimensionless simulations), or None."""
        if self.time_unit == "beat":
            return 1.0
        return self.meta.get("beat_frequency_hz")

    @property
    def length_unit(self) -> str:
        return self.meta.get("units", {}).get("length", "um")

    @property
    def time_unit(self) -> str:
        return self.meta.get("units", {}).get("time", "s")

    # ---- structure -----------------------------------------------------------
    @property
    def track_ids(self) -> list[str]:
        return list(pd.unique(self.data["track_id"]))

    def __len__(self) -> int:
        return self.data["track_id"].nunique()

    def __iter__(self) -> Iterator[tuple[str, pd.DataFrame]]:
        """Iterate ``(track_id, rows)`` in track order."""
        for tid, g in self.data.groupby("track_id", sort=False):
            yield str(tid), g

    def track(self, track_id: str) -> pd.DataFrame:
        return self.data[self.data["track_id"] == str(track_id)]

    def subset(self, track_ids) -> "Tracks":
        ids = {str(t) for t in track_ids}
        cl = self.centreline
        if cl is not None:
            cl = cl[cl["track_id"].astype(str).isin(ids)]
        return Tracks(self.data[self.data["track_id"].isin(ids)], self.meta,
                      [p for p in self.problems if p.track_id in ids or p.track_id is None], cl)

    @property
    def is_3d(self) -> bool:
        return "z" in self.data.columns and bool(self.data["z"].notna().any())

    @property
    def orientation_kind(self) -> OrientationKind:
        return orientation_kind(self.data)

    @staticmethod
    def positions(rows: pd.DataFrame) -> np.ndarray:
        """``(n, 3)`` positions of one track (z = 0 when absent)."""
        cols = [c for c in POSITION_COLUMNS if c in rows.columns]
        p = rows[cols].to_numpy(float)
        if p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(len(p))])
        return p

    rotations = staticmethod(track_rotations)
    axes = staticmethod(track_axes)

    def copy(self) -> "Tracks":
        import copy

        cl = None if self.centreline is None else self.centreline.copy()
        return Tracks(self.data.copy(), copy.deepcopy(self.meta), list(self.problems), cl)

    def __repr__(self) -> str:
        return (f"Tracks({len(self)} tracks, {len(self.data)} rows, orientation={self.orientation_kind}, "
                f"units={self.length_unit}/{self.time_unit}, fps={self.fps})")
