"""Reading rerun recordings back (tests, quick checks, scripts): numpy arrays and tables.

:func:`read_rrd` turns every entity of a ``.rrd`` file into a DataFrame (one row per logged row,
timelines as numbers, components as numpy arrays); :func:`rrd_summary` lists the chunks.
Uses :class:`rerun.chunk.RrdReader` (rerun-sdk 0.41).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


def _flat_values(arr) -> np.ndarray | None:
    """Arrow values (primitive or fixed-size lists of them) -> numpy ``(m,)`` or ``(m, k)``."""
    import pyarrow as pa

    if pa.types.is_fixed_size_list(arr.type):
        inner = _flat_values(arr.flatten())
        return None if inner is None else inner.reshape(-1, arr.type.list_size)
    if pa.types.is_integer(arr.type) or pa.types.is_floating(arr.type) or pa.types.is_boolean(arr.type):
        return arr.to_numpy(zero_copy_only=False)
    return None


def _column_rows(col) -> list:
    """One Arrow column of a chunk -> one entry per row: numpy array, list of arrays, or Python value."""
    import pyarrow as pa

    if pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
        offs = np.asarray(col.offsets)
        inner = col.flatten()
        inner_rows: list | np.ndarray | None
        if pa.types.is_list(inner.type) or pa.types.is_large_list(inner.type):
            inner_rows = _column_rows(inner)
        else:
            inner_rows = _flat_values(inner)
        if inner_rows is not None:
            offs = offs - offs[0]
            return [inner_rows[a:b] for a, b in zip(offs[:-1], offs[1:])]
    return col.to_pylist()


def read_rrd(path: str | Path, entity: str | None = None) -> dict[str, pd.DataFrame]:
    """Read a recording back: entity path -> DataFrame of its time-indexed rows.

    Each DataFrame has one row per logged row, sorted by time: timeline columns (``time`` or
    ``beats`` in seconds/beats, ``sample`` as integers) and component columns (e.g.
    ``"Points3D:positions"``) holding one numpy array per row (float32, as rerun stores them).
    Static data of the entity is in ``df.attrs["static"]`` (component -> value); purely static
    entities have an empty frame. ``entity`` restricts the read to one path.
    """
    import pyarrow as pa
    import rerun.chunk as rrc

    temporal: dict[str, list[pd.DataFrame]] = {}
    static: dict[str, dict] = {}
    for ch in rrc.RrdReader(str(path)).stream():
        ep = ch.entity_path
        if entity is not None and ep != entity:
            continue
        rb = ch.to_record_batch()
        data = {}
        for name, col in zip(rb.schema.names, rb.columns):
            if name.startswith("rerun.controls"):
                continue
            if pa.types.is_duration(col.type):
                data[name] = col.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9
            elif ":" not in name:
                data[name] = col.to_numpy(zero_copy_only=False)
            else:
                data[name] = _column_rows(col)
        if ch.is_static:
            static.setdefault(ep, {}).update({k: v[-1] for k, v in data.items()})
        else:
            temporal.setdefault(ep, []).append(pd.DataFrame(data))
    out = {}
    for ep in list(temporal) + [e for e in static if e not in temporal]:
        parts = temporal.get(ep)
        df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
        key = "sample" if "sample" in df.columns else next((c for c in df.columns if ":" not in c), None)
        if key is not None:
            df = df.sort_values(key, kind="stable").reset_index(drop=True)
        df.attrs["static"] = static.get(ep, {})
        out[ep] = df
    return out


def rrd_summary(path: str | Path) -> pd.DataFrame:
    """Entities in a recording: ``entity, static, rows, timelines, components`` (one row per chunk)."""
    import rerun.chunk as rrc

    rows = []
    for ch in rrc.RrdReader(str(path)).stream():
        names = [n for n in ch.to_record_batch().schema.names if ":" in n]
        rows.append({"entity": ch.entity_path, "static": ch.is_static, "rows": ch.num_rows,
                     "timelines": ",".join(ch.timeline_names), "components": ",".join(names)})
    return pd.DataFrame(rows, columns=["entity", "static", "rows", "timelines", "components"])
