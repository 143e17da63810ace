"""Canonical CSV / Parquet track tables with their JSON sidecar (and optional centreline table).

Files: ``tracks.csv`` (or ``.parquet``) with the columns of ``data_schema/tracks.schema.json``,
``tracks.csv.meta.json`` (``data_schema/meta.schema.json``) and, for tracks derived from a
flagellum centreline (SpermQ-MF), ``tracks.csv.centreline.parquet`` named in the sidecar's
``centreline_file``.
"""
from __future__ import annotations

import contextlib
import csv
import json
import os
from pathlib import Path

from typing import Literal

import numpy as np
import pandas as pd

from ..problems import Problem
from ..schema import track_columns, track_fields, validate_meta
from ..limits import check_regular_file, positive_finite, read_json
from ..tracks import Tracks, meta_errors
from .delimited import read_table

CENTRELINE_COLUMNS = ["track_id", "t", "s", "x", "y", "z"]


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

    Values that break ``meta.schema.json`` or cannot be used (``fps``, ``beat_frequency_hz``,
    ``flagellum_length_um`` not finite and > 0; ``units`` not an object) are left out and
    appended to ``problems`` (kind ``sidecar_schema``) when a list is given, else raised as
    ``ValueError``. A sidecar that is not a JSON object, is larger than 16 MiB, nests deeper than
    64 levels or is not a regular file always raises ``ValueError``.
    """
    side = sidecar_path(path)
    if not side.exists() and not side.is_symlink():
        return {}
    meta = read_json(side, "sidecar")
    if not isinstance(meta, dict):
        raise ValueError(f"{side}: a sidecar must be a JSON object ({{...}}), got a JSON {type(meta).__name__}")
    errors: dict[str, list[str]] = {}
    for e in validate_meta(meta):
        key, _, _ = e.partition("/")
        errors.setdefault(key.partition(":")[0], []).append(e)
    for key, msg in meta_errors(meta).items():
        errors.setdefault(key, []).append(msg)
    if errors and problems is None:
        raise ValueError(f"{side}: sidecar does not follow data_schema/meta.schema.json: "
                         + "; ".join(m for ms in errors.values() for m in ms))
    for key, msgs in errors.items():
        assert problems is not None  # (raised above otherwise)
        problems.append(Problem("sidecar_schema", f"sidecar value {key!r} not used: " + "; ".join(dict.fromkeys(msgs)),
                                file=str(side), column=key))
        meta.pop(key, None)
    return meta


def read_canonical_frame(path: Path, problems: list[Problem] | None = None) -> pd.DataFrame:
    """Raw canonical table; canonical columns read as strings are coerced later (reported).

    CSV: UTF-8 or Latin-1, ``,`` ``;`` or tab delimited (decimal comma with ``;``/tab), track
    ids exactly as written; unreadable lines are reported in ``problems`` and left out.
    """
    if path.suffix.lower() in (".parquet", ".pq"):
        try:
            return pd.read_parquet(path)
        except Exception as exc:  # pyarrow raises ArrowInvalid/OSError for corrupt files
            raise ValueError(f"{path}: not a readable Parquet file ({type(exc).__name__}: {exc})") from None
    # read numbers as float where possible; a bad cell makes the column object -> coerced + reported
    return read_table(path, dtype=canonical_dtypes(), text_columns=("track_id",), problems=problems)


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
    path = Path(path)
    problems: list[Problem] = []
    check_regular_file(path, "track")
    df = read_canonical_frame(path, problems)
    meta = canonical_meta(path, problems, fps)
    tracks = finalize_canonical(df, meta, problems, path, head_axis_forward=head_axis_forward)
    cl = meta.get("centreline_file")
    if cl:
        cl_path = path.with_name(cl)
        if cl_path.exists():
            tracks.centreline = pd.read_parquet(check_regular_file(cl_path, "centreline"))
        else:
            tracks.problems.append(Problem("missing_centreline", f"sidecar names centreline file {cl!r}, "
                                           "which does not exist", severity="warning", file=str(path)))
    return tracks


def canonical_meta(path: Path, problems: list[Problem], fps: float | None = None) -> dict:
    """The sidecar of a canonical table as its reader uses it (``source_file``; ``fps`` overriding)."""
    meta = read_sidecar(path, problems)
    meta.setdefault("source_file", str(path))
    if fps is not None:
        meta["fps"] = positive_finite(fps, "fps", f"{path}: ")
    return meta


def finalize_canonical(df: pd.DataFrame, meta: dict, problems: list[Problem], path: Path, *,
                       head_axis_forward: bool = False, check_lookalike_ids: bool = True) -> Tracks:
    """A raw canonical table (or one partition of it, with its file rows in ``_row``) -> Tracks."""
    from .finalize import finalize_tracks

    canon = set(track_columns())
    extra = [c for c in df.columns if c not in canon and c != "_row"]
    return finalize_tracks(df, meta, problems, file=str(path), source_format="canonical", canonical_units=True,
                           head_axis_forward=head_axis_forward, keep_columns=extra,
                           check_lookalike_ids=check_lookalike_ids)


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
    written as ``null`` (strict JSON). The sidecar is serialised first (unserialisable metadata
    fails before anything is written); each file is written to a temporary file next to it and
    renamed once complete, so an interrupted write never leaves a truncated table or sidecar.
    """
    path = Path(path)
    df = _ordered(tracks.data)
    centreline = getattr(tracks, "centreline", None)
    side_text = _sidecar_text(tracks.meta, path, centreline is not None)
    with _atomic(path) as tmp:
        if _is_parquet(path):
            df.to_parquet(tmp, index=False)
        else:
            df.to_csv(tmp, index=False, quoting=_csv_quoting(df["track_id"]))
    if centreline is not None:
        with _atomic(centreline_path(path)) as tmp:
            centreline.to_parquet(tmp, index=False)
    with _atomic(sidecar_path(path)) as tmp:
        tmp.write_text(side_text, encoding="utf-8")
    return path


def _is_parquet(path: Path) -> bool:
    return path.suffix.lower() in (".parquet", ".pq")


def _ordered(data: pd.DataFrame) -> pd.DataFrame:
    """Columns in schema order, non-canonical ones after them."""
    canon = [c for c in track_columns() if c in data.columns]
    return data[canon + [c for c in data.columns if c not in canon]]


def _csv_quoting(track_ids) -> Literal[0, 2]:
    """A carriage return in an id is not quoted by pandas' minimal quoting: quote every text cell then."""
    cr = any("\r" in str(t) for t in pd.unique(pd.Series(track_ids, dtype=object))) if len(track_ids) else False
    return csv.QUOTE_NONNUMERIC if cr else csv.QUOTE_MINIMAL


def _sidecar_text(meta: dict, path: Path, centreline: bool) -> str:
    """The sidecar as strict JSON, serialised before any file is written (unserialisable metadata fails first)."""
    meta = dict(meta)
    meta.pop("centreline_file", None)
    if centreline:
        meta["centreline_file"] = centreline_path(path).name
    return json.dumps(strict_json(meta), indent=2, default=_json_default, allow_nan=False)


def write_partitions(parts, path: str | Path) -> tuple[int, int, list[Problem]]:
    """Write the partitions of :func:`~spermtrack.io.iter_tracks` as one canonical table + sidecar.

    The file is written one partition at a time (memory of one partition) and holds what
    :func:`write_tracks` writes for the whole table when ``parts.in_order`` (tracks in id order;
    Parquet row groups of one partition each); written atomically as :func:`write_tracks`. Not
    for tracks with a centreline.

    Returns
    -------
    (n_tracks, n_rows, problems)
        Tracks and rows written, and every problem found while reading (``parts.problems``
        first, then those of each partition).
    """
    path = Path(path)
    problems = list(parts.problems)
    side_text = _sidecar_text(parts.meta, path, False)
    quoting = _csv_quoting(parts.track_ids)
    n_tracks = n_rows = 0
    with _atomic(path) as tmp:
        writer = None
        try:
            for i, part in enumerate(parts):
                problems.extend(part.problems)
                df = _ordered(part.data)
                n_tracks, n_rows = n_tracks + len(part), n_rows + len(df)
                if _is_parquet(path):
                    import pyarrow as pa
                    import pyarrow.parquet as pq

                    if writer is None:
                        table = pa.Table.from_pandas(df, preserve_index=False)
                        writer = pq.ParquetWriter(tmp, table.schema)
                    else:
                        table = pa.Table.from_pandas(df, schema=writer.schema, preserve_index=False)
                    writer.write_table(table)
                else:
                    df.to_csv(tmp, index=False, quoting=quoting, mode="w" if i == 0 else "a", header=i == 0)
        finally:
            if writer is not None:
                writer.close()
        if not tmp.exists():  # no partition: a header-only table
            raise ValueError(f"{parts.path}: no rows to write")
    with _atomic(sidecar_path(path)) as tmp:
        tmp.write_text(side_text, encoding="utf-8")
    return n_tracks, n_rows, problems


@contextlib.contextmanager
def _atomic(target: Path):
    """A temporary path next to ``target``, renamed onto it when the block succeeds (removed otherwise)."""
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
