"""Validation report: schema and data problems of a track table, each with track, rows and reason.

Everything is driven by ``data_schema/tracks.schema.json`` (columns, types, required,
constraints, column groups, tolerances) and ``meta.schema.json`` (the sidecar); nothing here
repeats a column list. Canonical CSV/Parquet files are checked in chunks (bounded memory,
vectorised checks), so a million-row file takes seconds; other formats are imported first
(their import problems are part of the report).

Checks (``Problem.kind``): ``missing_column``, ``unknown_column``, ``incomplete_group``,
``not_a_number``, ``missing_value`` (empty/NaN cells), ``out_of_range`` (schema min/max),
``non_increasing_time``, ``duplicate_time``, ``gap`` (a step longer than ``gap_factor`` times the
expected one: ``1/fps`` from the sidecar, else the track's median step), ``single_sample``,
``quaternion_norm``, ``quaternion_sign`` (a sign flip between consecutive samples),
``director_norm``, ``director_orthonormality``, ``sidecar_schema``, ``mixed_units``.
Rows are 0-based data rows (header excluded) of the file, or of ``tracks.data`` for a
:class:`Tracks` object.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..limits import MAX_ABS_VALUE, check_regular_file
from ..problems import Problem, format_rows
from ..schema import column_groups, tolerances, track_fields
from ..tracks import Tracks
from .delimited import NUMBER_NA, sniff

MAX_ROWS_KEPT = 10_000  # per (kind, track, column): beyond this only the count grows


@dataclass
class _Collector:
    """Accumulates row-level findings per (kind, track, column) across chunks."""

    file: str | None
    found: dict = field(default_factory=dict)

    def add(self, kind: str, severity: str, message: str, tids: np.ndarray, rows: np.ndarray,
            column: str | None = None) -> None:
        if len(rows) == 0:
            return
        codes, uniq = pd.factorize(pd.Series(tids, dtype=object), use_na_sentinel=True)
        order = np.argsort(codes, kind="stable")
        codes, rows = codes[order], rows[order]
        start = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
        for c, part in zip(codes[start], np.split(rows, start[1:])):
            key = (kind, severity, None if c < 0 else str(uniq[c]), column)
            entry = self.found.setdefault(key, {"severity": severity, "message": message, "rows": [], "n": 0, "kept": 0})
            entry["n"] += len(part)
            if entry["kept"] < MAX_ROWS_KEPT:
                keep = part[: MAX_ROWS_KEPT - entry["kept"]]
                entry["rows"].append(keep)
                entry["kept"] += len(keep)

    def problems(self) -> list[Problem]:
        out = []
        for (kind, _, tid, column), e in self.found.items():
            rows = np.concatenate(e["rows"]) if e["rows"] else np.array([], int)
            p = Problem(kind, e["message"], severity=e["severity"], file=self.file, track_id=tid,
                        rows=format_rows(rows) + (",..." if e["n"] > e["kept"] else ""), n_rows=int(e["n"]),
                        column=column)
            out.append(p)
        return out


@dataclass
class _State:
    """What one chunk passes to the next: last sample per track, row counts, step estimates."""

    last_t: dict = field(default_factory=dict)
    last_row: dict = field(default_factory=dict)
    last_q: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    step: dict = field(default_factory=dict)


def _schema_columns(columns: list[str], file: str | None) -> tuple[list[Problem], list[str]]:
    """Header problems: missing required, unknown, incomplete groups. Returns (problems, numeric cols)."""
    problems = []
    fields = {f["name"]: f for f in track_fields()}
    for name, f in fields.items():
        if f.get("constraints", {}).get("required") and name not in columns:
            problems.append(Problem("missing_column", f"required column {name!r} is missing", file=file, column=name))
    for c in columns:
        if c not in fields:
            problems.append(Problem("unknown_column", f"column {c!r} is not in the track schema (kept, not used)",
                                    severity="info", file=file, column=c))
    for group, cols in column_groups().items():
        present = [c for c in cols if c in columns]
        if present and len(present) < len(cols):
            problems.append(Problem("incomplete_group", f"orientation group {group!r} needs {cols}, has only {present}",
                                    file=file, column=",".join(present)))
    numeric = [n for n, f in fields.items() if f["type"] in ("number", "integer") and n in columns]
    return problems, numeric


def _check_chunk(df: pd.DataFrame, offset: int, numeric: list[str], state: _State, col: _Collector,
                 fps: float | None, gap_factor: float) -> None:
    """Vectorised data checks on one chunk of rows (file rows ``offset ...``)."""
    n = len(df)
    rows = np.arange(offset, offset + n)
    tol = tolerances()
    fields = {f["name"]: f for f in track_fields()}
    tid_raw = df["track_id"] if "track_id" in df.columns else pd.Series([None] * n)
    no_tid = tid_raw.isna().to_numpy()
    tids = tid_raw.astype(str).to_numpy(dtype=object)
    tids[no_tid] = None
    if no_tid.any():
        col.add("missing_value", "error", "empty track_id", np.full(no_tid.sum(), None, object), rows[no_tid], "track_id")
    vals = {}
    for c in numeric:
        s = df[c]
        if not pd.api.types.is_numeric_dtype(s):
            num = pd.to_numeric(s, errors="coerce")
            bad = (num.isna() & s.notna()).to_numpy()
            col.add("not_a_number", "error", f"non-numeric value in {c!r}", tids[bad], rows[bad], c)
            s = num
        v = s.to_numpy(float)
        inf = np.isinf(v)
        col.add("non_finite", "error", f"infinite value in {c!r} (treated as empty on import)", tids[inf], rows[inf], c)
        bound = MAX_ABS_VALUE.get(c)
        if bound is not None:
            with np.errstate(invalid="ignore"):
                big = ~inf & (np.abs(v) > bound)
            col.add("out_of_limits", "error", f"|{c}| larger than {bound:g} (treated as empty on import)",
                    tids[big], rows[big], c)
        vals[c] = v
        nan = np.isnan(v)
        required = fields[c].get("constraints", {}).get("required")
        group = fields[c].get("group")
        if required:
            col.add("missing_value", "error", f"empty/NaN {c!r}", tids[nan], rows[nan], c)
        elif group is None:
            # optional plain column (z): NaN only reported when the column is otherwise used
            if nan.any() and not nan.all():
                col.add("missing_value", "warning", f"empty/NaN {c!r} in some rows", tids[nan], rows[nan], c)
        cons = fields[c].get("constraints", {})
        with np.errstate(invalid="ignore"):
            oor = np.zeros(n, bool)
            if "minimum" in cons:
                oor |= v < cons["minimum"] - 1e-9
            if "maximum" in cons:
                oor |= v > cons["maximum"] + 1e-9
        col.add("out_of_range", "error", f"{c!r} outside [{cons.get('minimum')}, {cons.get('maximum')}]",
                tids[oor], rows[oor], c)
    for group, cols in column_groups().items():
        if not all(c in vals for c in cols):
            continue
        m = np.column_stack([vals[c] for c in cols])
        nan = np.isnan(m)
        partial = nan.any(axis=1) & ~nan.all(axis=1)
        col.add("missing_value", "error", f"orientation group {group!r} partly empty", tids[partial], rows[partial], cols[0])
        ok = ~nan.any(axis=1)
        dev = np.abs(np.linalg.norm(np.where(ok[:, None], m, 0), axis=1) - 1)
        kind = "quaternion_norm" if group == "quaternion" else "director_norm"
        # full director frames (e1 and e3) follow the repair tolerance, as the importer does
        full_frame = group != "quaternion" and all(c in vals for c in ("e1x", "e1y", "e1z"))
        e_tol = tol["director_orthonormal_repair"] if full_frame else tol["quaternion_norm_error"]
        w_tol = 1e-6 if full_frame else tol["quaternion_norm_warn"]
        err = ok & (dev > e_tol)
        warn = ok & ~err & (dev > w_tol)
        col.add(kind, "error", f"{group} norm differs from 1 by more than {e_tol}: orientation unusable",
                tids[err], rows[err], cols[0])
        col.add(kind, "warning", f"{group} norm differs from 1 by more than {w_tol} (normalised on import)",
                tids[warn], rows[warn], cols[0])
    if all(c in vals for c in ("e1x", "e1y", "e1z", "e3x", "e3y", "e3z")):
        e1 = np.column_stack([vals[c] for c in ("e1x", "e1y", "e1z")])
        e3 = np.column_stack([vals[c] for c in ("e3x", "e3y", "e3z")])
        dot = np.abs(np.einsum("ij,ij->i", e1, e3))
        with np.errstate(invalid="ignore"):
            err = dot > tol["director_orthonormal_repair"]
            warn = ~err & (dot > 1e-6)
        col.add("director_orthonormality", "error", f"|e1 . e3| > {tol['director_orthonormal_repair']}: orientation "
                "unusable", tids[err], rows[err], "e1x")
        col.add("director_orthonormality", "warning", "e1 and e3 not orthogonal (|e1 . e3| > 1e-6; repaired on import)",
                tids[warn], rows[warn], "e1x")
    # ---- per-track sequence checks (carry the previous chunk's last sample) ----
    has_t = "t" in vals
    keep = ~no_tid & (np.isfinite(vals["t"]) if has_t else True)
    codes, uniq = pd.factorize(pd.Series(tids[keep], dtype=object))
    cnt = np.bincount(codes, minlength=len(uniq))
    for u, k in zip(uniq, cnt):
        state.counts[u] = state.counts.get(u, 0) + int(k)
    if not has_t or not keep.any():
        return
    t = vals["t"][keep]
    r = rows[keep]
    q = np.column_stack([vals[c] for c in ("qw", "qx", "qy", "qz")])[keep] if all(c in vals for c in ("qw", "qx", "qy", "qz")) else None
    order = np.argsort(codes, kind="stable")
    codes_s, t_s, r_s = codes[order], t[order], r[order]
    first = np.ones(len(codes_s), bool)
    first[1:] = codes_s[1:] != codes_s[:-1]
    prev_t = np.empty_like(t_s)
    prev_t[1:] = t_s[:-1]
    starts = np.flatnonzero(first)
    prev_t[starts] = [state.last_t.get(uniq[c], np.nan) for c in codes_s[starts]]
    dt = t_s - prev_t
    tid_s = np.asarray(uniq, dtype=object)[codes_s]
    dup, back = dt == 0, dt < 0
    col.add("duplicate_time", "error", "time repeats within the track", tid_s[dup], r_s[dup], "t")
    col.add("non_increasing_time", "error", "time goes backwards within the track (rows out of order?)",
            tid_s[back], r_s[back], "t")
    pos = dt > 0
    if fps:
        expected = np.full(len(dt), 1.0 / fps)
    else:
        med = pd.Series(np.where(pos, dt, np.nan)).groupby(codes_s).median()
        for code, step in zip(med.index.to_numpy(), med.to_numpy()):
            state.step.setdefault(uniq[code], step)
        expected = np.array([state.step.get(u, np.nan) for u in uniq])[codes_s]
    with np.errstate(invalid="ignore"):
        gap = pos & (dt > gap_factor * expected)
    col.add("gap", "warning", f"time step longer than {gap_factor} x the expected "
            f"{'1/fps' if fps else 'median step'} (missing samples before this row)", tid_s[gap], r_s[gap], "t")
    if q is not None:
        q_s = q[order]
        prev_q = np.empty_like(q_s)
        prev_q[1:] = q_s[:-1]
        prev_q[starts] = [state.last_q.get(uniq[c], np.full(4, np.nan)) for c in codes_s[starts]]
        with np.errstate(invalid="ignore"):
            flip = np.einsum("ij,ij->i", q_s, prev_q) < 0
        col.add("quaternion_sign", "info", "quaternion sign flips between consecutive samples (same rotation; "
                "made continuous on import)", tid_s[flip], r_s[flip], "qw")
    last = np.flatnonzero(np.append(first[1:], True))
    for i in last:
        state.last_t[uniq[codes_s[i]]] = t_s[i]
        state.last_row[uniq[codes_s[i]]] = r_s[i]
        if q is not None:
            state.last_q[uniq[codes_s[i]]] = q_s[i]


def _finish(state: _State, col: _Collector) -> None:
    singles = [t for t, n in state.counts.items() if n == 1]
    for tid in singles:
        row = state.last_row.get(tid)
        col.found[("single_sample", "warning", tid, None)] = {
            "severity": "warning", "message": "track has a single sample (no motion can be measured)",
            "rows": [np.array([row])] if row is not None else [], "n": 1, "kept": 1}


def validate_table(df: pd.DataFrame, meta: dict | None = None, *, file: str | None = None,
                   gap_factor: float = 1.5) -> list[Problem]:
    """Schema and data checks of one in-memory canonical table (rows = ``df`` positions)."""
    problems, numeric = _schema_columns(list(df.columns), file)
    col, state = _Collector(file), _State()
    _check_chunk(df.reset_index(drop=True), 0, numeric, state, col, (meta or {}).get("fps"), gap_factor)
    _finish(state, col)
    return problems + col.problems()


def _iter_chunks(path: Path, chunksize: int, encoding: str = "utf-8"):
    if path.suffix.lower() in (".parquet", ".pq"):
        import pyarrow.parquet as pq

        pf = pq.ParquetFile(path)
        yield list(pf.schema_arrow.names)
        for batch in pf.iter_batches(batch_size=chunksize):
            yield batch.to_pandas()
        return
    with open(path, "rb") as fh:
        head = fh.read(65536).decode(encoding, errors="replace")
    sep, decimal = sniff(head, path.suffix.lower())
    kw: dict[str, Any] = dict(sep=sep, decimal=decimal, encoding=encoding, keep_default_na=False)
    raw = [str(c) for c in pd.read_csv(path, nrows=0, **kw).columns]
    yield [c.strip() for c in raw]
    na = {c: ([""] if c.strip() == "track_id" else NUMBER_NA) for c in raw}
    dtypes = {c: str for c in raw if c.strip() == "track_id"}
    for chunk in pd.read_csv(path, chunksize=chunksize, dtype=dtypes, na_values=na, engine="c", low_memory=False,
                             **kw):
        yield chunk.rename(columns=lambda c: str(c).strip())


def validate_file(path: str | Path, *, chunksize: int = 100_000, gap_factor: float = 1.5) -> list[Problem]:
    """Validate a canonical CSV/Parquet file chunk by chunk (memory bounded by ``chunksize`` rows).

    CSV files may be UTF-8 or Latin-1 and ``,`` ``;`` or tab delimited. A file with lines the
    CSV parser cannot read (an unterminated quote) is imported instead, so the report names
    each bad line as the importer does.
    """
    from .canonical import read_canonical, read_sidecar

    path = check_regular_file(path, "track")
    problems: list[Problem] = []
    meta = read_sidecar(path, problems)
    for encoding in ("utf-8", "latin-1"):
        try:
            found = _validate_chunks(path, chunksize, gap_factor, meta, encoding)
        except UnicodeDecodeError:
            continue
        except pd.errors.ParserError:
            return validate(read_canonical(path), gap_factor=gap_factor)
        if encoding != "utf-8":
            found.insert(0, Problem("encoding", "file is not UTF-8: read as Latin-1", severity="info", file=str(path)))
        return problems + found
    raise AssertionError("unreachable: Latin-1 decodes every byte")


def _validate_chunks(path: Path, chunksize: int, gap_factor: float, meta: dict, encoding: str) -> list[Problem]:
    chunks = _iter_chunks(path, chunksize, encoding)
    try:
        columns = next(chunks)
    except pd.errors.EmptyDataError as exc:
        raise ValueError(f"{path}: cannot read as a CSV table ({exc})") from None
    problems, numeric = _schema_columns(columns, str(path))
    col, state = _Collector(str(path)), _State()
    offset = 0
    for chunk in chunks:
        _check_chunk(chunk, offset, numeric, state, col, meta.get("fps"), gap_factor)
        offset += len(chunk)
    if offset == 0:
        problems.append(Problem("no_rows", "the table has no data rows (header only?)", file=str(path)))
    _finish(state, col)
    return problems + col.problems()


def validate(tracks_or_path: Tracks | str | Path, *, format: str = "auto", chunksize: int = 100_000,
             gap_factor: float = 1.5, **options) -> list[Problem]:
    """Every schema and data problem of a track table or file.

    Parameters
    ----------
    tracks_or_path : Tracks or path
        A :class:`Tracks` (its import problems are included) or a file. Canonical CSV/Parquet
        files are streamed in chunks of ``chunksize`` rows; other formats are imported with
        :func:`~spermtrack.io.read_tracks` (``format``, ``**options``) and then checked.
    gap_factor : float
        A time step longer than this many expected steps is reported as a ``gap``.

    Returns
    -------
    list of Problem
        Empty when the table is clean. Severity ``error``: rows or tracks that cannot be used;
        ``warning``: usable but suspect or repaired; ``info``: notes.
    """
    if isinstance(tracks_or_path, Tracks):
        tr = tracks_or_path
        return list(tr.problems) + validate_table(tr.data, tr.meta, file=tr.meta.get("source_file"),
                                                  gap_factor=gap_factor)
    path = Path(tracks_or_path)
    from .read import detect_format, read_tracks

    check_regular_file(path, "track")
    fmt = detect_format(path) if format == "auto" else format
    if fmt == "canonical" and not options:
        from .read import _guarded

        return _guarded(validate_file, path, fmt, {"chunksize": chunksize, "gap_factor": gap_factor})
    return validate(read_tracks(path, format=format, **options), gap_factor=gap_factor)
