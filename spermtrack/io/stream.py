"""Reading a large track file partition by partition: memory proportional to one partition.

:func:`iter_tracks` returns a :class:`TrackPartitions`: an iterable of :class:`~spermtrack.Tracks`,
each holding whole tracks (a track is never split; a track whose rows straddle a Parquet row
group or a CSV chunk goes whole into one partition), read and checked exactly as
:func:`~spermtrack.io.read_tracks` reads the whole file (the same repairs, the same problems,
row numbers of the original file).

How: a first pass reads only the ``track_id`` column (Parquet: column by row group; CSV: in
chunks) and finds where each track's rows start and end. When every track's rows are
contiguous in the file (as :func:`~spermtrack.io.write_tracks` writes them), the partitions are
cut between tracks at about ``rows_per_partition`` rows and read one at a time: Parquet as
record batches, CSV with the C parser in chunks. Otherwise (a canonical file whose tracks are
interleaved, another format, import options that remap or convert, conditioning, a
centreline) the whole file is read with :func:`~spermtrack.io.read_tracks` and the
partitions are cut from it; :attr:`TrackPartitions.streamed` says which.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pandas as pd

from ..limits import check_regular_file
from ..problems import Problem
from ..tracks import Tracks

#: Rows per partition by default (about 60 MB of canonical columns with orientation).
DEFAULT_ROWS_PER_PARTITION = 500_000
#: Rows per CSV chunk / Parquet record batch of the passes over the file.
CHUNK_ROWS = 131_072
PARQUET_SUFFIXES = (".parquet", ".pq")


@dataclass
class TrackPartitions:
    """The partitions of one track file, read one at a time on iteration.

    Attributes
    ----------
    path : Path
        The file.
    meta : dict
        Its metadata (sidecar), as each partition's ``Tracks.meta`` has it.
    problems : list of Problem
        Problems of the whole file found before the partitions are read (sidecar values,
        encoding, look-alike track ids; with ``streamed=False`` every problem not tied to a
        track). Each partition's ``problems`` hold those of its own rows and tracks; together
        they are the problems :func:`~spermtrack.io.read_tracks` reports.
    bounds : list of (int, int)
        Data-row ranges of the partitions: rows of the file when ``streamed``, else of the
        table read.
    streamed : bool
        The partitions are read from the file one at a time (memory of one partition);
        False: the whole table was read first.
    in_order : bool
        The partitions come in track order, so their tables put end to end are the table
        :func:`~spermtrack.io.read_tracks` returns (tracks sorted by id), index included. False
        when the file holds its tracks in another order: each partition is sorted on its own and
        the index counts the rows of the partitions in the order they come (so a row number an
        analysis cites is not that of the whole table).
    n_rows : int
        Data rows of the file (streamed) or of the table read.
    track_ids : list of str
        Every track id, in the order the partitions hold them.
    """

    path: Path
    meta: dict
    problems: list[Problem]
    bounds: list[tuple[int, int]]
    streamed: bool
    in_order: bool
    n_rows: int
    track_ids: list[str]
    _reader: Any = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.bounds)

    @property
    def n_tracks(self) -> int:
        return len(self.track_ids)

    def __iter__(self) -> Iterator[Tracks]:
        return self._reader()


def iter_tracks(path: str | Path, rows_per_partition: int = DEFAULT_ROWS_PER_PARTITION, format: str = "auto",
                conditioning=None, **options) -> TrackPartitions:
    """A track file as partitions of whole tracks, read one at a time (see the module docs).

    Parameters
    ----------
    path : str or Path
        Track file, any format :func:`~spermtrack.io.read_tracks` reads; canonical CSV and
        Parquet files with each track's rows together are streamed.
    rows_per_partition : int
        About this many rows per partition (a partition holds at least one whole track).
    format, conditioning, **options
        As :func:`~spermtrack.io.read_tracks`; only ``head_axis_forward`` and ``fps`` keep a
        canonical file streamed.

    Returns
    -------
    TrackPartitions
        Iterable of :class:`~spermtrack.Tracks`; ``len()`` is the number of partitions.

    Raises
    ------
    ValueError
        As :func:`~spermtrack.io.read_tracks`, naming the file.
    """
    from .read import _guarded, detect_format

    path = check_regular_file(Path(path), "track")
    rows_per_partition = max(1, int(rows_per_partition))
    fmt = detect_format(path) if format == "auto" else format
    streamable = (fmt == "canonical" and conditioning is None and not set(options) - {"head_axis_forward", "fps"})
    if streamable:
        found = _guarded(_plan, path, fmt, {"rows_per_partition": rows_per_partition, **options})
        if found is not None:
            return found
    return _in_memory(path, rows_per_partition, format, conditioning, options)


def _in_memory(path: Path, rows_per_partition: int, format: str, conditioning, options: dict) -> TrackPartitions:
    from ..parallel import partition_bounds
    from .read import read_tracks

    tracks = read_tracks(path, format=format, conditioning=conditioning, **options)
    n = len(tracks.data)
    bounds = partition_bounds(tracks, -(-n // rows_per_partition)) if n else []

    def reader() -> Iterator[Tracks]:
        for a, b in bounds:
            data = tracks.data.iloc[a:b]
            ids = set(pd.unique(data["track_id"]))
            cl = tracks.centreline
            part_cl = None if cl is None else cl[cl["track_id"].astype(str).isin(ids)]
            part = Tracks(data, tracks.meta, [p for p in tracks.problems if p.track_id in ids], part_cl)
            part.data.index = data.index
            yield part

    return TrackPartitions(path, tracks.meta, [p for p in tracks.problems if p.track_id is None], bounds,
                           streamed=False, in_order=True, n_rows=n, track_ids=tracks.track_ids,
                           _reader=reader)


# ---- the first pass: where each track's rows are -----------------------------------------

def _id_chunks_parquet(path: Path):
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)
    if "track_id" not in pf.schema_arrow.names:
        return None
    return pf.metadata.num_rows, _parquet_ids(pf, pc)


def _parquet_ids(pf, pc):
    for i in range(pf.metadata.num_row_groups):
        col = pf.read_row_group(i, columns=["track_id"]).column(0).combine_chunks()
        enc = pc.dictionary_encode(col)
        codes = pc.fill_null(enc.indices, -1).to_numpy(zero_copy_only=False).astype(np.int64)
        yield codes, enc.dictionary.to_pylist()


def _csv_options(path: Path, encoding: str) -> dict | None:
    from .delimited import NUMBER_NA, _decode_head, number_parsing, sniff

    with open(path, "rb") as fh:
        head, _ = _decode_head(fh.read(65536))
    sep, decimal = sniff("\n".join(head.splitlines()[:21]), path.suffix.lower())
    opts: dict[str, Any] = dict(sep=sep, encoding=encoding)
    raw = [str(c) for c in pd.read_csv(path, nrows=0, **opts).columns]
    tid = [c for c in raw if c.strip() == "track_id"]
    if len(tid) != 1:
        return None
    na = {c: ([""] if c == tid[0] else NUMBER_NA) for c in raw}
    parsing = number_parsing(path)  # as the whole-file reader
    if parsing.get("engine") == "python":  # too slow to stream: the whole-file reader
        return None
    return dict(opts, decimal=decimal, keep_default_na=False, na_values=na, engine="c", _tid=tid[0], **parsing)


def _csv_ids(path: Path, opts: dict):
    kw = {k: v for k, v in opts.items() if not k.startswith("_")}
    tid = opts["_tid"]
    for chunk in pd.read_csv(path, usecols=[tid], dtype={tid: str}, chunksize=CHUNK_ROWS, **kw):
        codes, uniq = pd.factorize(chunk[tid], use_na_sentinel=True)
        yield codes.astype(np.int64), list(uniq)


def _plan(path: Path, rows_per_partition: int, head_axis_forward: bool = False,
          fps: float | None = None) -> TrackPartitions | None:
    """The streamed partitions of a canonical file, or None when it cannot be streamed."""
    from .canonical import canonical_meta, finalize_canonical
    from .finalize import _id_text, lookalike_ids, rows_reordered

    problems: list[Problem] = []
    meta = canonical_meta(path, problems, fps)
    if meta.get("centreline_file"):
        return None
    parquet = path.suffix.lower() in PARQUET_SUFFIXES
    opts = None
    if parquet:
        try:
            found = _id_chunks_parquet(path)
            scanned = None if found is None else _scan(found[1], _id_text)
        except Exception:  # not readable as Parquet, or ids of an odd type: the whole-file reader says why
            return None
    else:
        scanned = None
        for encoding in ("utf-8-sig", "latin-1"):
            try:
                opts = _csv_options(path, encoding)
                if opts is None:
                    return None
                scanned = _scan(_csv_ids(path, opts), _id_text)
            except UnicodeDecodeError:
                continue
            except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError):
                return None  # unreadable lines: the in-memory reader reports them line by line
            if encoding == "latin-1":
                problems.append(Problem("encoding", "file is not UTF-8: read as Latin-1", severity="info",
                                        file=str(path)))
            break
    if scanned is None:
        return None
    n_rows, starts, texts = scanned
    if n_rows == 0 or len(set(texts)) != len(texts):  # no rows, or a track's rows not together
        return None
    problems.extend(lookalike_ids(texts, str(path)))
    in_order = texts == sorted(texts)
    if not in_order:  # each partition is sorted on its own; the note is about the file
        problems.append(rows_reordered(str(path)))
    cuts = np.unique(starts[np.clip(np.searchsorted(starts, np.arange(1, -(-n_rows // rows_per_partition))
                                                    * rows_per_partition), 0, len(starts) - 1)])
    edges = np.unique(np.r_[0, cuts[cuts > 0], n_rows])
    bounds = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
    options = {"head_axis_forward": head_axis_forward}
    if parquet:
        import pyarrow.parquet as pq

        empty = pq.ParquetFile(path).schema_arrow.empty_table().to_pandas()
    else:
        assert opts is not None
        kw = {k: v for k, v in opts.items() if not k.startswith("_")}
        empty = pd.read_csv(path, nrows=0, dtype={opts["_tid"]: str}, **kw).rename(columns=lambda c: str(c).strip())
    # the metadata every partition gets (source format, units, head-axis convention, ...)
    meta = finalize_canonical(empty, copy.deepcopy(meta), [], path, check_lookalike_ids=False, **options).meta

    def reader() -> Iterator[Tracks]:
        frames = _parquet_frames(path, bounds) if parquet or opts is None else _csv_frames(path, bounds, opts)
        return _partitions(path, frames, meta, options, bounds, problems)

    return TrackPartitions(path, meta, problems, bounds, streamed=True, in_order=in_order, n_rows=n_rows,
                           track_ids=texts, _reader=reader)


def _scan(chunks, id_text) -> tuple[int, np.ndarray, list[str]]:
    """``(rows, start row of each track, its id)`` from ``(codes, uniques)`` chunks of the id column.

    Rows without an id belong to no track (the reader reports them); a track continuing from
    one chunk into the next is one track.
    """
    offset, starts, texts = 0, [], []  # type: tuple[int, list[np.ndarray], list[str]]
    for codes, uniq in chunks:
        names = np.array([id_text(u) for u in uniq] + [None], dtype=object)  # last: the missing id (-1)
        usable = np.array([n is not None for n in names])
        codes = np.where(codes < 0, len(uniq), codes)
        has = np.flatnonzero(usable[codes])
        if len(has):
            cv = codes[has]  # integer codes: runs found without comparing texts
            first = np.flatnonzero(np.r_[True, cv[1:] != cv[:-1]])
            run_texts = names[cv[first]].tolist()
            if texts and run_texts[0] == texts[-1]:
                first, run_texts = first[1:], run_texts[1:]  # the last track of the previous chunk goes on
            starts.append(has[first] + offset)
            texts.extend(run_texts)
        offset += len(codes)
    return offset, (np.concatenate(starts) if starts else np.array([], np.int64)), texts


# ---- the second pass: the partitions -------------------------------------------------------

def _parquet_frames(path: Path, bounds: list[tuple[int, int]]) -> Iterator[pd.DataFrame]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    # pre_buffer=False: with read-ahead buffering, iter_batches keeps every row group it has read
    # in Arrow's memory pool (pyarrow 26: memory growing with the file instead of one row group)
    pf = pq.ParquetFile(path, pre_buffer=False)
    batches, have = [], 0
    source = pf.iter_batches(batch_size=CHUNK_ROWS)
    for a, b in bounds:
        while have < b - a:
            batch = next(source)
            batches.append(batch)
            have += batch.num_rows
        table = pa.Table.from_batches(batches, schema=pf.schema_arrow)
        yield table.slice(0, b - a).to_pandas()
        rest = table.slice(b - a)
        batches, have = rest.to_batches(), rest.num_rows
        del table, rest


def _csv_frames(path: Path, bounds: list[tuple[int, int]], opts: dict) -> Iterator[pd.DataFrame]:
    kw = {k: v for k, v in opts.items() if not k.startswith("_")}
    text = ("track_id",)
    pieces: list[pd.DataFrame] = []
    have = 0
    source = pd.read_csv(path, dtype={opts["_tid"]: str}, chunksize=CHUNK_ROWS, **kw)
    for a, b in bounds:
        while have < b - a:
            chunk = next(source).rename(columns=lambda c: str(c).strip())
            if kw["decimal"] == ",":  # as the whole-file reader: cells that did not parse as numbers
                for c in chunk.columns:
                    if c not in text and not pd.api.types.is_numeric_dtype(chunk[c]):
                        chunk[c] = chunk[c].str.replace(",", ".", regex=False)
            pieces.append(chunk)
            have += len(chunk)
        frame = pd.concat(pieces, ignore_index=True) if len(pieces) > 1 else pieces[0].reset_index(drop=True)
        yield frame.iloc[: b - a]
        rest = frame.iloc[b - a:]
        pieces, have = ([rest] if len(rest) else []), len(rest)
        del frame


def _partitions(path: Path, frames: Iterator[pd.DataFrame], meta: dict, options: dict,
                bounds: list[tuple[int, int]], before: list[Problem]) -> Iterator[Tracks]:
    from .canonical import finalize_canonical

    seen: set = {_note_key(p) for p in before}
    out_row = 0
    for (a, b), df in zip(bounds, frames):
        df = df.assign(_row=np.arange(a, b))
        part = finalize_canonical(df, copy.deepcopy(meta), [], path, check_lookalike_ids=False, **options)
        kept = []
        for p in part.problems:  # a note about the whole file (rows sorted on import) once only
            key = _note_key(p)
            if p.track_id is None and not p.rows:
                if key in seen:
                    continue
                seen.add(key)
            kept.append(p)
        part.problems = kept
        part.data.index = pd.RangeIndex(out_row, out_row + len(part.data))
        out_row += len(part.data)
        yield part


def _note_key(p: Problem) -> tuple:
    return (p.kind, p.message, p.severity, p.column)
