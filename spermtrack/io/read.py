"""Format dispatch for :func:`read_tracks`."""
from __future__ import annotations

from pathlib import Path

from ..tracks import Tracks
from .canonical import read_canonical


def read_tracks(path: str | Path, format: str = "auto", **options) -> Tracks:
    """Read a track file into the canonical :class:`~spermtrack.Tracks`.

    Parameters
    ----------
    path : str or Path
        Input file.
    format : str
        ``"auto"`` (by suffix and content) or an importer name.
    **options
        Importer options.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if format in ("auto", "canonical"):
        return read_canonical(path)
    raise ValueError(f"unknown format {format!r}")
