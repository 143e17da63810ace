"""Canonical CSV / Parquet track tables with their JSON sidecar."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..schema import track_columns, track_fields, validate_meta
from ..tracks import Tracks


def canonical_dtypes() -> dict:
    """pandas dtypes of the canonical columns, from the schema (string -> str, number -> float64)."""
    return {f["name"]: (str if f["type"] == "string" else "float64") for f in track_fields()}


def sidecar_path(path: str | Path) -> Path:
    """``tracks.csv`` -> ``tracks.csv.meta.json``."""
    path = Path(path)
    return path.with_name(path.name + ".meta.json")


def read_sidecar(path: str | Path) -> dict:
    side = sidecar_path(path)
    if not side.exists():
        return {}
    with open(side, encoding="utf-8") as fh:
        meta = json.load(fh)
    errors = validate_meta(meta)
    if errors:
        raise ValueError(f"{side}: sidecar does not follow data_schema/meta.schema.json: " + "; ".join(errors))
    return meta


def read_canonical(path: str | Path) -> Tracks:
    """Read a canonical ``.csv`` or ``.parquet`` track table and its sidecar (no repair)."""
    path = Path(path)
    if path.suffix.lower() in (".parquet", ".pq"):
        df = pd.read_parquet(path)
    else:
        df = pd.read_csv(path, dtype=canonical_dtypes())
    meta = read_sidecar(path)
    meta.setdefault("source_file", str(path))
    return Tracks(df, meta)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_tracks(tracks: Tracks, path: str | Path) -> Path:
    """Write the canonical table (``.csv`` or ``.parquet`` by suffix) and ``<path>.meta.json``.

    Columns are written in schema order; non-canonical columns are kept after them.
    Floats are written with full precision (round trip without loss).
    """
    path = Path(path)
    canon = [c for c in track_columns() if c in tracks.data.columns]
    extra = [c for c in tracks.data.columns if c not in canon]
    df = tracks.data[canon + extra]
    if path.suffix.lower() in (".parquet", ".pq"):
        df.to_parquet(path, index=False)
    else:
        df.to_csv(path, index=False, float_format="%.17g")
    with open(sidecar_path(path), "w", encoding="utf-8") as fh:
        json.dump(tracks.meta, fh, indent=2, default=_json_default)
    return path
