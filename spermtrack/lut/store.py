"""LUT file format: Parquet + provenance + content hash (``data_schema/lut.schema.json``).

A lookup table is one tidy Parquet file, one row per grid point. Its provenance is
stored as JSON under the Parquet key-value metadata key ``spermtrack.lut``; a sha256
content hash over that metadata and every column is verified on load, so a modified
or truncated table is refused. Nothing is pickled.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from ..limits import check_regular_file, loads_json
from ..schema import load_schema
from .grid import Grid

#: format versions this code can read
KNOWN_SCHEMA_VERSIONS = ("1",)

#: grid-point parameters and bookkeeping columns (everything else is an observable)
POINT_COLUMNS = ["family", "model", "k", "i_asym", "i_oop", "asymmetry", "out_of_plane",
                 "B", "alpha", "kappa0", "tau", "status", "error", "elapsed_s"]


class LUTError(ValueError):
    """A lookup table that cannot be used (unreadable, tampered, unknown version, malformed)."""


def lut_schema() -> dict:
    """The declared LUT format (``data_schema/lut.schema.json``)."""
    return load_schema("lut")


def schema_version() -> str:
    return lut_schema()["schema_version"]


def metadata_key() -> bytes:
    return lut_schema()["metadata_key"].encode()


def required_columns() -> list[str]:
    return [f["name"] for f in lut_schema()["fields"] if f["constraints"].get("required") and not f.get("pattern")]


def column_units(columns) -> dict[str, str | None]:
    """Unit of each column, from the schema (CASA columns by their pattern)."""
    fields = {f["name"]: f["unit"] for f in lut_schema()["fields"] if not f.get("pattern")}
    casa_units = {"VCL": "um/s", "VSL": "um/s", "VAP": "um/s", "LIN": None, "STR": None, "WOB": None,
                  "ALH_mean": "um", "ALH_max": "um", "BCF": "Hz"}
    out = {}
    for c in columns:
        if c in fields:
            out[c] = fields[c]
        elif c.startswith("casa_") and c.rsplit("_", 1)[-1] in ("3d", "2d", "dev"):
            p = c[len("casa_"):].rsplit("_", 1)
            out[c] = None if p[1] == "dev" else casa_units.get(p[0])
        else:
            out[c] = None
    return out


# ---------------------------------------------------------------------------- hashing
def _json_safe(o):
    if isinstance(o, dict):
        return {str(k): _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return _json_safe(o.tolist())
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else repr(f)  # 'nan', 'inf' as strings: strict JSON
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return o


def _column_bytes(s: pd.Series) -> bytes:
    if pd.api.types.is_bool_dtype(s):
        return np.ascontiguousarray(s.to_numpy(bool)).tobytes()
    if pd.api.types.is_integer_dtype(s):
        return np.ascontiguousarray(s.to_numpy(np.int64)).tobytes()
    if pd.api.types.is_float_dtype(s):
        return np.ascontiguousarray(s.to_numpy(np.float64)).tobytes()
    return "\x1f".join("" if pd.isna(v) else str(v) for v in s).encode()


def _kind(s: pd.Series) -> str:
    if pd.api.types.is_bool_dtype(s):
        return "bool"
    if pd.api.types.is_integer_dtype(s):
        return "int"
    if pd.api.types.is_float_dtype(s):
        return "float"
    return "str"


def content_hash(data: pd.DataFrame, meta: dict) -> str:
    """``"sha256:..."`` over the metadata (without ``content_hash``/``created``) and every column.

    Columns enter by name, kind and values, in table order, so reordering rows or
    columns, editing a value, or dropping rows all change the hash.
    """
    h = hashlib.sha256()
    m = {k: v for k, v in meta.items() if k not in ("content_hash", "created")}
    h.update(json.dumps(_json_safe(m), sort_keys=True).encode())
    h.update(f"rows={len(data)}".encode())
    for c in data.columns:
        h.update(f"\x1e{c}:{_kind(data[c])}\x1e".encode())
        h.update(_column_bytes(data[c]))
    return "sha256:" + h.hexdigest()


# ---------------------------------------------------------------------------- the table
@dataclass
class LUT:
    """A lookup table: tidy DataFrame (one row per grid point) plus provenance.

    Attributes
    ----------
    data : pandas.DataFrame
        Columns per ``data_schema/lut.schema.json`` (parameters, status, exact observables in
        L / beats / deg, CASA columns in um, um/s, Hz).
    meta : dict
        Provenance (families and grids, discretisation, head, eps, package version, creation
        time, content hash, ...).
    path : Path or None
        File it was loaded from.
    """

    data: pd.DataFrame
    meta: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def families(self) -> list[str]:
        """Model families in the table, e.g. ``["xyz-kpi", "xyz-k2pi", "xyz-k3pi", "kappa"]``."""
        return [f["family"] for f in self.meta.get("families", [])]

    def grid(self, family: str) -> Grid:
        for f in self.meta.get("families", []):
            if f["family"] == family:
                return Grid.from_dict(f)
        raise KeyError(f"family {family!r} not in this LUT (it has {self.families})")

    def family(self, family: str) -> pd.DataFrame:
        """Rows of one family, sorted by (i_asym, i_oop)."""
        if family not in self.families:
            raise KeyError(f"family {family!r} not in this LUT (it has {self.families})")
        d = self.data[self.data["family"] == family]
        return d.sort_values(["i_asym", "i_oop"]).reset_index(drop=True)

    @property
    def observable_columns(self) -> list[str]:
        return [c for c in self.data.columns if c not in POINT_COLUMNS]

    def __len__(self) -> int:
        return len(self.data)

    def __repr__(self) -> str:
        n_fail = int((self.data["status"] != "ok").sum()) if "status" in self.data else 0
        src = f", {self.path}" if self.path else ""
        return f"LUT({len(self)} points, families={self.families}, failed={n_fail}{src})"

    def save(self, path: str | Path) -> Path:
        """Write the table (recomputing its content hash) and return the path."""
        return write_lut(self.data, self.meta, path)


def finalise_meta(data: pd.DataFrame, meta: dict) -> dict:
    """Complete the provenance that depends on the data (counts, units, schema version, hash)."""
    meta = dict(meta)
    meta["schema_version"] = schema_version()
    meta["n_points"] = int(len(data))
    meta["n_failed"] = int((data["status"] != "ok").sum())
    meta["columns"] = column_units(data.columns)
    meta = _json_safe(meta)
    meta["content_hash"] = content_hash(data, meta)
    return meta


def write_lut(data: pd.DataFrame, meta: dict, path: str | Path) -> Path:
    """Write ``data`` + ``meta`` as a LUT Parquet file (atomically: temp file, then rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    missing = [c for c in required_columns() if c not in data.columns]
    if missing:
        raise LUTError(f"cannot write {path}: missing required LUT columns {missing}")
    data = data.reset_index(drop=True)
    meta = finalise_meta(data, meta)
    table = pa.Table.from_pandas(data, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           metadata_key(): json.dumps(meta).encode()})
    tmp = path.with_name(path.name + ".tmp")
    # page CRCs catch corrupted bytes that the content hash cannot see (e.g. in page statistics)
    pq.write_table(table, tmp, compression="zstd", write_page_checksum=True)
    tmp.replace(path)
    return path


def default_lut_path() -> Path:
    """The bundled default LUT (``spermtrack/data/default_lut.parquet``)."""
    return Path(str(resources.files("spermtrack") / "data" / "default_lut.parquet"))


def load(path: str | Path | None = None, verify: bool = True) -> LUT:
    """Read a LUT file and verify it.

    Parameters
    ----------
    path : str or Path, optional
        LUT Parquet file; None loads the bundled default LUT.
    verify : bool
        Check the content hash (default). A table whose hash does not match is refused.

    Returns
    -------
    LUT

    Raises
    ------
    LUTError
        Unreadable/truncated file, no spermtrack metadata, unknown schema version, missing
        columns, or content hash mismatch (modified file). The message names the file.
    FileNotFoundError
        No such file.
    """
    import pyarrow.parquet as pq

    p = default_lut_path() if path is None else Path(path)
    if not p.exists():
        if path is None:
            raise FileNotFoundError(f"{p}: the bundled default LUT is missing (broken installation?); "
                                    "build one with `spermtrack build-lut` and pass --lut")
        raise FileNotFoundError(f"{p}: no such LUT file")
    try:
        check_regular_file(p, "LUT")
    except (IsADirectoryError, ValueError) as exc:
        raise LUTError(str(exc)) from None
    try:
        table = pq.read_table(p, page_checksum_verification=True)
    except Exception as exc:  # pyarrow raises ArrowInvalid/OSError for truncated files
        raise LUTError(f"{p}: not a readable Parquet file (truncated or corrupted?): {exc}") from None
    raw = (table.schema.metadata or {}).get(metadata_key())
    if raw is None:
        raise LUTError(f"{p}: not a spermtrack LUT (no '{metadata_key().decode()}' metadata in the Parquet file)")
    try:
        meta = loads_json(raw, "LUT metadata")
    except ValueError as exc:  # not JSON, not UTF-8, too large or too deeply nested
        raise LUTError(f"{p}: LUT metadata cannot be used (corrupted?): {exc}") from None
    if not isinstance(meta, dict):
        raise LUTError(f"{p}: LUT metadata must be a JSON object, got a JSON {type(meta).__name__}")
    version = str(meta.get("schema_version"))
    if version not in KNOWN_SCHEMA_VERSIONS:
        raise LUTError(f"{p}: LUT schema version {version!r} is not supported by this spermtrack "
                       f"(it reads {', '.join(KNOWN_SCHEMA_VERSIONS)}); use a matching spermtrack version "
                       "or rebuild the table with `spermtrack build-lut`")
    try:
        data = table.to_pandas()
    except Exception as exc:  # corrupted pandas metadata
        raise LUTError(f"{p}: cannot convert the table (corrupted?): {exc}") from None
    missing = [c for c in required_columns() if c not in data.columns]
    if missing:
        raise LUTError(f"{p}: LUT lacks required columns {missing}")
    if verify:
        stored = meta.get("content_hash")
        actual = content_hash(data, meta)
        if stored != actual:
            raise LUTError(f"{p}: content hash mismatch: the table was modified or truncated after it was built "
                           f"(stored {stored}, computed {actual}); rebuild it with `spermtrack build-lut`")
    check_structure(data, meta, p)
    return LUT(data, meta, p)


def check_structure(data: pd.DataFrame, meta: dict, where: str | Path = "LUT") -> None:
    """Refuse a table whose families do not describe its rows (even when its hash is valid).

    Every entry of ``meta["families"]`` must be a grid description :meth:`Grid.from_dict`
    accepts, family names must be unique, and each family must have exactly one row per grid
    point, with ``i_asym``/``i_oop`` inside the grid.

    Raises
    ------
    LUTError
        Naming the file and the first inconsistency.
    """
    families = meta.get("families")
    if not isinstance(families, list) or not families:
        raise LUTError(f"{where}: LUT metadata 'families' must be a non-empty list of grid descriptions")
    names = []
    for i, f in enumerate(families):
        try:
            if not isinstance(f, dict):
                raise TypeError(f"a JSON {type(f).__name__}, not an object")
            grid = Grid.from_dict(f)
        except (KeyError, TypeError, ValueError) as exc:
            raise LUTError(f"{where}: LUT metadata families[{i}] is not a grid description "
                           f"({type(exc).__name__}: {exc})") from None
        name = f.get("family", grid.family)
        if name != grid.family:
            raise LUTError(f"{where}: LUT metadata families[{i}] is named {name!r} but describes {grid.family!r}")
        rows = data[data["family"] == name]
        ia, io = rows["i_asym"].to_numpy(), rows["i_oop"].to_numpy()
        inside = (ia >= 0) & (ia < grid.asymmetry.size) & (io >= 0) & (io < grid.out_of_plane.size)
        if len(rows) != len(grid) or not inside.all() or len(set(zip(ia.tolist(), io.tolist()))) != len(rows):
            raise LUTError(f"{where}: family {name!r} has {len(rows)} rows for a {len(grid)}-point grid "
                           "(or indices outside it): the table does not match its metadata")
        names.append(name)
    if len(set(names)) != len(names):
        raise LUTError(f"{where}: LUT metadata lists a family twice: {names}")
    extra = sorted(set(map(str, data["family"].unique())) - set(names))
    if extra:
        raise LUTError(f"{where}: rows of families {extra} that the metadata does not describe")
