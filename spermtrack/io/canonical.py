"""Canonical CSV / Parquet track tables with their JSON sidecar (and optional centreline table).

Files: ``tracks.csv`` (or ``.parquet``) with the columns of ``data_schema/tracks.schema.json``,
``tracks.csv.meta.json`` (``data_schema/meta.schema.json``) and, for tracks derived from a
flagellum centreline (SpermQ-MF), ``tracks.csv.centreline.parquet`` named in the sidecar's
``centreline_file``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..problems import Problem
from ..schema import track_columns, track_fields, validate_meta
from ..tracks import Tracks

CENTRELINE_COLUMNS = ["track_id", "t", "s", "x", "y", "z"]
#: exact float parsing of the shortest-repr text we write (pandas >= 3 parses exactly by default)
EXACT_FLOATS: dict = {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}


def canonical_dtypes() -> dict:
    """pandas dtypes of the canonical columns, from the schema (string -> str, number -> float64)."""
    return {f["name"]: (str if f["type"] == "string" else "float64") for f in track_fields()}


def sidecar_path(path: str | Path) -> Path:
    """``tracks.csv`` -> ``tracks.csv.meta.json``."""
    path = Path(path)
    return path.with_name(path.name + ".meta.json")


def centreline_path(path: str | Path) -> Path:
    """``tracks.csv`` -> ``tracks.csv.centreline.parquet``."""
    path = Path(path)
    return path.with_name(path.name + ".centreline.parquet")


def read_sidecar(path: str | Path, problems: list[Problem] | None = None) -> dict:
    """The sidecar of ``path`` (``{}`` when there is none).

    Schema violations are appended to ``problems`` (kind ``sidecar_schema``) when a list is
    given, else raised as ``ValueError``; a sidecar that is not JSON always raises.
    """
    side = sidecar_path(path)
    if not side.exists():
        return {}
    try:
        with open(side, encoding="utf-8") as fh:
            meta = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{side}: not valid JSON ({exc})") from None
    errors = validate_meta(meta)
    if errors and problems is None:
        raise ValueError(f"{side}: sidecar does not follow data_schema/meta.schema.json: " + "; ".join(errors))
    for e in errors:
        assert problems is not None  # errors without a problems list raised above
        problems.append(Problem("sidecar_schema", f"sidecar does not follow meta.schema.json: {e}", file=str(side)))
    return meta


def read_canonical_frame(path: Path, **read_csv_kw) -> pd.DataFrame:
    """Raw canonical table: canonical columns read as strings are coerced later (reported)."""
    if path.suffix.lower() in (".parquet", ".pq"):
        return pd.read_parquet(path)
    # read numbers as float where possible; a bad cell makes the column object -> coerced + reported
    try:
        return pd.read_csv(path, dtype=canonical_dtypes(), **EXACT_FLOATS, **read_csv_kw)
    except ValueError:
        return pd.read_csv(path, dtype={"track_id": str}, **EXACT_FLOATS, **read_csv_kw)


def read_canonical(path: str | Path, *, head_axis_forward: bool = False, fps: float | None = None) -> Tracks:
    """Read a canonical ``.csv`` or ``.parquet`` track table with its sidecar.

    Cells that are empty or not numbers, rows without a required value and non-unit or
    sign-flipped quaternions are repaired or removed *and reported* in ``Tracks.problems``;
    a clean file is read back bit for bit.

    Parameters
    ----------
    path : str or Path
        ``.csv`` or ``.parquet`` file.
    head_axis_forward : bool
        The file's head axis points forward: flip it (recorded in the sidecar).
    fps : float, optional
        Frame rate to record in the sidecar (overrides the sidecar's value).
    """
    from .finalize import finalize_tracks

    path = Path(path)
    problems: list[Problem] = []
    df = read_canonical_frame(path)
    meta = read_sidecar(path, problems)
    meta.setdefault("source_file", str(path))
    if fps is not None:
        meta["fps"] = float(fps)
    canon = set(track_columns())
    extra = [c for c in df.columns if c not in canon]
    tracks = finalize_tracks(df, meta, problems, file=str(path), source_format="canonical",
                             canonical_units=True, head_axis_forward=head_axis_forward, keep_columns=extra)
    cl = meta.get("centreline_file")
    if cl:
        cl_path = path.with_name(cl)
        if cl_path.exists():
            tracks.centreline = pd.read_parquet(cl_path)
        else:
            tracks.problems.append(Problem("missing_centreline", f"sidecar names centreline file {cl!r}, "
                                           "which does not exist", severity="warning", file=str(path)))
    return tracks


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def strict_json(obj):
    """Copy of ``obj`` that strict JSON readers accept: non-finite floats become ``None``.

    Infinite periods and pitches (a swimmer that does not rotate, ``rotates: false``) and
    NaN would otherwise be written as the non-standard tokens ``Infinity``/``NaN``.
    """
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, (float, np.floating)) and not np.isfinite(obj):
        return None
    return obj


def write_tracks(tracks: Tracks, path: str | Path) -> Path:
    """Write the canonical table (``.csv`` or ``.parquet`` by suffix) and ``<path>.meta.json``.

    Columns are written in schema order; non-canonical columns are kept after them.
    Floats are written as the shortest text that reads back to the same number (no loss). When the tracks
    carry a centreline (``tracks.centreline``), it goes to ``<path>.centreline.parquet`` and
    the sidecar's ``centreline_file`` names it. Non-finite numbers in the metadata are
    written as ``null`` (strict JSON).
    """
    path = Path(path)
    canon = [c for c in track_columns() if c in tracks.data.columns]
    extra = [c for c in tracks.data.columns if c not in canon]
    df = tracks.data[canon + extra]
    if path.suffix.lower() in (".parquet", ".pq"):
        df.to_parquet(path, index=False)
    else:
        df.to_csv(path, index=False)  # shortest repr that round-trips: lossless, no 17-digit noise
    meta = dict(tracks.meta)
    centreline = getattr(tracks, "centreline", None)
    if centreline is not None:
        cl = centreline_path(path)
        centreline.to_parquet(cl, index=False)
        meta["centreline_file"] = cl.name
    else:
        meta.pop("centreline_file", None)
    with open(sidecar_path(path), "w", encoding="utf-8") as fh:
        json.dump(strict_json(meta), fh, indent=2, default=_json_default, allow_nan=False)
    return path
