"""trackpy-style tables: columns ``x, y[, z], frame, particle`` (positions often in pixels)."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..limits import check_regular_file
from ..tracks import Tracks
from .delimited import header_names
from .generic import from_dataframe, read_generic

TRACKPY_MAP = {"track_id": "particle", "frame": "frame", "x": "x", "y": "y"}


def _map(columns) -> dict:
    m = dict(TRACKPY_MAP)
    if "z" in columns:
        m["z"] = "z"
    return m


def from_trackpy(df: pd.DataFrame, fps: float, *, units: str = "um", pixel_size_um: float | None = None,
                 **options) -> Tracks:
    """Canonical :class:`Tracks` from a trackpy linked DataFrame (``tp.link`` output).

    Parameters
    ----------
    df : DataFrame
        Columns ``x, y[, z], frame, particle`` (extra trackpy columns such as ``mass`` are ignored).
    fps : float
        Frames per second (time = frame / fps, in s).
    units : str
        Length unit of x, y, z: ``"um"`` (default) or ``"px"`` with ``pixel_size_um``.
    pixel_size_um : float, optional
        um per pixel.
    """
    missing = [c for c in ("x", "y", "frame", "particle") if c not in df.columns]
    if missing:
        raise ValueError(f"not a trackpy table: missing column(s) {missing}")
    return from_dataframe(df.reset_index(drop=True), map=_map(df.columns), fps=fps, units=units,
                          pixel_size_um=pixel_size_um, source_format="trackpy", **options)


def read_trackpy(path: str | Path, *, fps: float | None = None, units: str = "um",
                 pixel_size_um: float | None = None, **options) -> Tracks:
    """Read a trackpy-style CSV (``x, y[, z], frame, particle``); ``fps`` is required."""
    path = check_regular_file(path, "track")
    head = header_names(path)
    return read_generic(path, map=_map(head), fps=fps, units=units, pixel_size_um=pixel_size_um,
                        source_format="trackpy", **options)
