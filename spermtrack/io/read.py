"""Format detection and dispatch for :func:`read_tracks`.

Formats (``format=``): ``canonical`` (CSV/Parquet + sidecar), ``generic`` (delimited table with
a column map), ``trackmate-csv``, ``trackmate-xml``, ``trackpy``, ``mat``, ``spermq-mf``.
``auto`` decides by suffix and, for text tables, by the first lines (:func:`detect_format`).
"""
from __future__ import annotations

from pathlib import Path

from ..schema import required_columns
from ..tracks import Tracks
from .generic import read_generic
from .matlab import read_mat
from .spermq import looks_like_spermq, read_spermq
from .trackmate_csv import looks_like_trackmate_csv, read_trackmate_csv
from .trackmate_xml import read_trackmate_xml
from .trackpy import read_trackpy

FORMATS = ["canonical", "generic", "trackmate-csv", "trackmate-xml", "trackpy", "mat", "spermq-mf"]


def _first_lines(path: Path, n: int = 2) -> list[str]:
    with open(path, "rb") as fh:
        head = fh.read(65536)
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff")
    return text.splitlines()[:n] or [""]


def _header_names(line: str) -> list[str]:
    sep = "\t" if "\t" in line else (";" if line.count(";") > line.count(",") else ",")
    return [c.strip().strip('"').lower() for c in line.split(sep)]


def detect_format(path: str | Path) -> str:
    """Name of the importer for ``path`` (by suffix, then by content).

    Raises
    ------
    ValueError
        When nothing matches (the message lists the formats and how to choose one).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".parquet", ".pq"):
        return "canonical"
    if suffix == ".xml":
        return "trackmate-xml"
    if suffix == ".mat":
        return "mat"
    first = _first_lines(path)[0]
    if looks_like_spermq(first) or path.name.lower().endswith(("_coordx.txt", "_coordy.txt", "_coordz.txt")):
        return "spermq-mf"
    if first.lstrip().startswith("<?xml") or first.lstrip().startswith("<TrackMate"):
        return "trackmate-xml"
    if looks_like_trackmate_csv(first):
        return "trackmate-csv"
    names = set(_header_names(first))
    if {"track_id", "t"} <= names or set(required_columns()) <= names:
        return "canonical"
    if {"x", "y", "frame", "particle"} <= names:
        return "trackpy"
    return "generic"


def read_tracks(path: str | Path, format: str = "auto", conditioning=None, **options) -> Tracks:
    """Read a track file into the canonical :class:`~spermtrack.Tracks`.

    Parameters
    ----------
    path : str or Path
        Input file (for SpermQ-MF, any of the three ``*_coordX/Y/Z.txt`` files).
    format : str
        ``"auto"`` (by suffix and content) or one of :data:`FORMATS`.
    conditioning : ConditioningSettings, dict or bool, optional
        Apply :func:`spermtrack.conditioning.condition` after import (``True``: default
        settings; a dict: :meth:`ConditioningSettings.from_options`). Default None: the table
        as imported.
    **options
        Importer options, e.g. ``map={"x": "PosX"}`` (or ``"x=PosX,y=PosY"``), ``fps``, ``units``
        (``um``, ``nm``, ``mm``, ``px``), ``pixel_size_um``, ``time_units``, ``head_axis_forward``;
        see the importer functions in :mod:`spermtrack.io`. Options an importer does not take
        raise ``TypeError``.

    Returns
    -------
    Tracks
        Positions in um, time in s (or the canonical file's own units); problems found on
        import (rows not used, repairs) in ``.problems``.
    """
    settings = _conditioning_settings(conditioning)
    tracks = _read(Path(path), format, **options)
    if settings is None:
        return tracks
    from ..conditioning import condition

    return condition(tracks, settings)


def _conditioning_settings(conditioning):
    if conditioning is None:
        return None
    from ..conditioning import ConditioningSettings

    return ConditioningSettings.coerce(conditioning)


def _read(path: Path, format: str, **options) -> Tracks:
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory, not a track file")
    fmt = detect_format(path) if format == "auto" else format
    if fmt == "canonical":
        from .canonical import read_canonical

        extra = set(options) - {"head_axis_forward", "fps"}
        if extra:
            if format == "auto":
                # map=, units= ... make no sense for a canonical table: read it as a generic one
                return read_generic(path, **options)
            raise ValueError(f"{path}: option(s) {sorted(extra)} not accepted by the canonical reader "
                             "(use format='generic' to remap or convert units)")
        return read_canonical(path, **options)
    readers = {"generic": read_generic, "trackmate-csv": read_trackmate_csv, "trackmate-xml": read_trackmate_xml,
               "trackpy": read_trackpy, "mat": read_mat, "spermq-mf": read_spermq}
    if fmt not in readers:
        raise ValueError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    try:
        return readers[fmt](path, **options)
    except TypeError as exc:
        if "unexpected keyword" in str(exc):
            raise ValueError(f"{path}: option not accepted by the {fmt} importer ({exc})") from None
        raise
