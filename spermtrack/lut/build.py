"""Build a lookup table: one simulation per grid point, in parallel.

Local builds use a process pool (one BLAS thread per worker: the per-point linear
systems are small, and parallelism over points beats threaded BLAS); the workers exit when
the parent process dies (no orphans). Given a Dask
scheduler address (or a ``distributed.Client``), the same tasks run on that cluster.
Each finished point is appended to a journal ``<output>.partial.jsonl`` as it arrives,
each line carrying its own sha256, so an interrupted build resumes from what it already
computed (a line whose hash does not match, e.g. an edited value, is computed again); the Parquet file is
written once every point is done, and the journal is then removed. A point whose
simulation raises is recorded with its error (``status = "failed"``), not fatal.
"""
from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
import time
import warnings
from datetime import UTC, datetime
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from .._version import __version__
from ..problems import format_rows
from .grid import Grid, as_grids
from .store import LUT, LUTError, required_columns, write_lut

DEFAULT_POINT_FUNCTION = "spermtrack.lut.point:simulate_point"
#: key of each journal line's own sha256 (over the line's other keys, canonical JSON)
LINE_HASH = "_line_sha256"

#: dimensional track made from each simulation for the CASA columns
DEFAULT_TRACK = {
    "flagellum_length_um": 45.0,   # human sperm (the simulator's head is sized for a 45 um flagellum)
    "beat_frequency_hz": 20.0,
    "fps": 200.0,
    "duration_s": 4.0,
    "view_axis": "z",              # 2D CASA on the lab xy plane (a microscope's view)
    "window_s": None,              # None: one beat period (the CASA default)
    "central_axis": [1.0, 0.0, 0.0],  # precession axis laid along lab x, in the focal plane
}


def _function_name(fn: Callable | str) -> str:
    if isinstance(fn, str):
        return fn
    mod, qual = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if not mod or "<" in qual or mod == "__main__":
        raise ValueError("point_function must be an importable top-level function (or 'module:function'), "
                         f"because workers import it by name; got {fn!r}")
    return f"{mod}:{qual}"


def _resolve(name: str) -> Callable:
    mod, _, attr = name.partition(":")
    obj: object = importlib.import_module(mod)
    for part in attr.split("."):
        obj = getattr(obj, part)
    if not callable(obj):
        raise TypeError(f"{name!r} is not a function")
    return obj


_CONTROLLER: list = []


def _controller():
    """The worker's ``ThreadpoolController``, made once: ``threadpool_limits`` rescans the loaded
    libraries on every call (about 1 ms, a hundredth of a point)."""
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0]


def run_point(point: dict, settings: dict, point_function: str = DEFAULT_POINT_FUNCTION) -> dict:
    """Evaluate one grid point on a worker: returns the point, its observables and status.

    Runs under one BLAS thread. Never raises for a failing simulation: the error type and
    message are returned in ``error`` with ``status = "failed"``.
    """
    t0 = time.perf_counter()
    out = dict(point)
    try:
        with _controller().limit(limits=1):
            values = _resolve(point_function)(point, settings)
        out.update(values)
        out["status"], out["error"] = "ok", ""
    except Exception as exc:  # recorded per point, by design
        out["status"], out["error"] = "failed", f"{type(exc).__name__}: {exc}"
    out["elapsed_s"] = time.perf_counter() - t0
    return out


def _key(p: dict) -> tuple:
    return (p["family"], int(p["i_asym"]), int(p["i_oop"]))


# ---------------------------------------------------------------------------- journal
def journal_path(output: str | Path) -> Path:
    output = Path(output)
    return output.with_name(output.name + ".partial.jsonl")


def _fingerprint(grids: list[Grid], settings: dict, point_function: str) -> dict:
    return {"families": [g.to_dict() for g in grids], "settings": settings, "point_function": point_function}


def _read_journal(path: Path, fingerprint: dict) -> dict[tuple, dict]:
    """Points already computed by an interrupted build with the same grid and settings."""
    done: dict[tuple, dict] = {}
    with open(path, encoding="utf-8") as fh:
        lines = fh.read().split("\n")
    try:
        header = json.loads(lines[0])
    except (json.JSONDecodeError, IndexError):
        raise LUTError(f"{path}: unreadable build journal; delete it to start the build afresh") from None
    if json.loads(json.dumps(fingerprint)) != header.get("fingerprint"):
        raise LUTError(f"{path}: an interrupted build with a different grid, settings or point function left "
                       "this journal; delete it (or pass resume=False / --no-resume) to start afresh")
    refused = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by the interruption: recompute that point
        if not isinstance(rec, dict) or rec.pop(LINE_HASH, None) != _line_hash(rec):
            refused.append(n)  # edited, or written without a hash: recompute that point
            continue
        try:
            key = _key(rec)
        except (KeyError, TypeError, ValueError):
            refused.append(n)
            continue
        if rec.get("status") == "ok":  # failed points are tried again on resume
            done[key] = rec
    if refused:
        warnings.warn(f"{path}: {len(refused)} journal line(s) fail their hash check (edited?), lines "
                      f"{format_rows(refused)}: those points are computed again", stacklevel=3)
    return done


def _line_hash(rec: dict) -> str:
    """sha256 of one journal record (without its hash), as canonical JSON."""
    return hashlib.sha256(json.dumps(rec, sort_keys=True).encode()).hexdigest()


def _journal_line(rec: dict) -> str:
    return json.dumps({**rec, LINE_HASH: _line_hash(rec)}) + "\n"


def _open_journal(path: Path, fingerprint: dict, fresh: bool):
    if fresh or not path.exists():
        fh = open(path, "w", encoding="utf-8")
        fh.write(json.dumps({"fingerprint": fingerprint, "started": _now()}) + "\n")
        fh.flush()
        return fh
    # drop a trailing partial line so appended records start on a fresh line
    with open(path, "rb+") as raw:
        data = raw.read()
        if data and not data.endswith(b"\n"):
            raw.truncate(data.rfind(b"\n") + 1)
    return open(path, "a", encoding="utf-8")


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


# ---------------------------------------------------------------------------- executors
def _iter_local(todo: list[dict], settings: dict, fname: str, workers: int):
    if workers <= 1:
        for p in todo:
            yield run_point(p, settings, fname)
        return
    from concurrent.futures.process import BrokenProcessPool
    from functools import partial

    from ..parallel import imap_completed

    # the package's one local pool (spawned workers, one BLAS thread, exit when this process dies)
    for i, fut in imap_completed(partial(run_point, settings=settings, point_function=fname), todo, workers):
        try:
            rec = fut.result()
        except BrokenProcessPool as exc:  # infrastructure, not the point: stop (resume later)
            raise RuntimeError(f"the local worker pool broke ({exc}); the points finished so far are in "
                               "the journal: run the build again to resume. (Running from stdin? Worker "
                               "processes re-import the main script: use a file or workers=1.)") from exc
        except Exception as exc:  # the point could not be sent or returned
            rec = {**todo[i], "status": "failed", "error": f"{type(exc).__name__}: {exc}", "elapsed_s": math.nan}
        yield rec


def _iter_dask(todo: list[dict], settings: dict, fname: str, scheduler):
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("building on a Dask cluster needs the 'dask' extra: pip install 'spermtrack[dask]'") from None
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        n = len(todo)
        futures = client.map(run_point, todo, [settings] * n, [fname] * n, pure=False)
        index = {f.key: p for f, p in zip(futures, todo)}
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except Exception as exc:  # worker lost, task could not run
                yield {**index[fut.key], "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                       "elapsed_s": math.nan}
    finally:
        if own:
            client.close()


# ---------------------------------------------------------------------------- assembly
def _assemble(grids: list[Grid], records: dict[tuple, dict]) -> pd.DataFrame:
    rows = []
    for g in grids:
        for p in g.points():
            rec = {k: v for k, v in records[_key(p)].items() if not k.startswith("_")}
            a_name, o_name = g.asymmetry_name, g.out_of_plane_name
            for name in ("B", "alpha", "kappa0", "tau"):
                rec[name] = rec["asymmetry"] if name == a_name else rec["out_of_plane"] if name == o_name else math.nan
            rows.append(rec)
    df = pd.DataFrame(rows)
    df = df.drop(columns=["length_convention"], errors="ignore")
    for c in required_columns():  # every point failed: the observable columns still exist (NaN)
        if c not in df.columns:
            df[c] = math.nan
    front = ["family", "model", "k", "i_asym", "i_oop", "asymmetry", "out_of_plane", "B", "alpha", "kappa0", "tau",
             "status", "error", "elapsed_s"]
    obs = [c for c in df.columns if c not in front]
    df = df[front + obs]
    for c in obs:
        if c == "rotates":
            df[c] = df[c].fillna(False).astype(bool)
        elif df[c].dtype == object:
            df[c] = pd.to_numeric(df[c], errors="coerce")
    df["i_asym"] = df["i_asym"].astype(np.int64)
    df["i_oop"] = df["i_oop"].astype(np.int64)
    df["error"] = df["error"].fillna("").astype(str)
    return df


def build(grid: Grid | Sequence[Grid], output: str | Path | None = None, workers: int | None = None,
          scheduler=None, *, settings: dict | None = None, point_function: Callable | str = DEFAULT_POINT_FUNCTION,
          resume: bool = True, progress: bool = True, max_new_points: int | None = None,
          command: str | None = None) -> LUT | None:
    """Simulate every grid point and write the lookup table.

    Parameters
    ----------
    grid : Grid or list of Grid
        Model families and their axes.
    output : str or Path, optional
        Parquet file to write. Needed for resume (the journal ``<output>.partial.jsonl`` sits
        next to it); None builds in memory only.
    workers : int, optional
        Local worker processes (default: all CPU cores). 1 runs in this process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``"tcp://host:8786"``) or a client: run the points on that cluster
        instead of the local pool (needs the ``dask`` extra).
    settings : dict, optional
        Simulation settings handed to the point function: ``head`` (semi-axes, L),
        ``discretisation`` (simulator keyword arguments), ``n_phases``, ``track`` (dimensional
        track for CASA, see :data:`DEFAULT_TRACK`), ``casa`` (bool, default: when available).
    point_function : callable or "module:function"
        ``f(point: dict, settings: dict) -> dict`` of observables; default the simulator.
    resume : bool
        Continue an interrupted build of the same grid/settings from its journal (default); points
        recorded as failed there are computed again.
    progress : bool
        Show a progress bar with ETA on stderr.
    max_new_points : int, optional
        Stop after computing this many new points (the journal keeps them; call again to go on).
        Returns None when the table is not complete.
    command : str, optional
        Command line recorded in the metadata.

    Returns
    -------
    LUT or None
        The table (also written to ``output``), or None if stopped by ``max_new_points``.
    """
    grids = as_grids(grid)
    fname = _function_name(point_function)
    settings = json.loads(json.dumps(_default_settings(settings)))
    fingerprint = _fingerprint(grids, settings, fname)
    points = [p for g in grids for p in g.points()]
    done: dict[tuple, dict] = {}
    jpath = journal_path(output) if output is not None else None
    if jpath is not None and resume and jpath.exists():
        keys = {_key(p) for p in points}
        done = {k: v for k, v in _read_journal(jpath, fingerprint).items() if k in keys}
    todo = [p for p in points if _key(p) not in done]
    if max_new_points is not None:
        todo = todo[:max_new_points]
    workers = workers or os.cpu_count() or 1
    journal = _open_journal(jpath, fingerprint, fresh=not resume) if jpath is not None else None
    if scheduler is not None:
        results = _iter_dask(todo, settings, fname, scheduler)
    else:
        results = _iter_local(todo, settings, fname, min(workers, max(len(todo), 1)))
    t_start = time.perf_counter()
    try:
        with _progress_bar(progress, len(points), len(done)) as advance:
            for rec in results:
                done[_key(rec)] = rec
                if journal is not None:
                    journal.write(_journal_line(rec))
                    journal.flush()
                advance(rec)
    finally:
        if journal is not None:
            journal.close()
    if len(done) < len(points):
        return None
    data = _assemble(grids, done)
    provenance: dict = next((r["_provenance"] for r in done.values() if r.get("_provenance")), {})
    meta = {
        "families": [g.to_dict() for g in grids],
        "head": provenance.get("head", settings.get("head") or {}),
        "discretisation": provenance.get("discretisation", settings.get("discretisation") or {}),
        "eps": provenance.get("eps", (settings.get("discretisation") or {}).get("eps")),
        "n_phases": provenance.get("n_phases", settings.get("n_phases")),
        "track": settings.get("track") if provenance.get("casa", settings.get("casa")) else None,
        "settings": settings,
        "point_function": fname,
        "package_version": __version__,
        "created": _now(),
        "command": command,
        "build_wall_s": time.perf_counter() - t_start,
        "scheduler": "dask" if scheduler is not None else f"local x{workers}",
    }
    if output is None:
        from .store import finalise_meta

        return LUT(data, finalise_meta(data, meta))
    write_lut(data, meta, output)
    if jpath is not None and jpath.exists():
        jpath.unlink()
    from .store import load

    return load(output)


def _default_settings(settings: dict | None) -> dict:
    s = dict(settings or {})
    s.setdefault("head", None)
    s.setdefault("discretisation", None)
    s.setdefault("n_phases", None)
    s["track"] = {**DEFAULT_TRACK, **(s.get("track") or {})}
    if s.get("casa") is None:
        try:
            importlib.import_module("spermtrack.casa").casa_parameters  # noqa: B018
            s["casa"] = True
        except (ImportError, AttributeError):
            s["casa"] = False
    return s


class _progress_bar:
    """Rich progress bar with ETA on stderr (or nothing), counting failed points too."""

    def __init__(self, enabled: bool, total: int, completed: int):
        self.enabled, self.total, self.completed = enabled, total, completed
        self.failed = 0

    def __enter__(self):
        if not self.enabled:
            return lambda rec: None
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        self.progress = Progress(TextColumn("[bold]building LUT"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
                                 TextColumn("ETA"), TimeRemainingColumn(),
                                 console=Console(stderr=True), transient=False)
        self.progress.__enter__()
        self.task = self.progress.add_task("lut", total=self.total, completed=self.completed, failed=0)

        def advance(rec):
            self.failed += rec.get("status") != "ok"
            self.progress.update(self.task, advance=1, failed=self.failed)

        return advance

    def __exit__(self, *exc):
        if self.enabled:
            self.progress.__exit__(*exc)
        return False
