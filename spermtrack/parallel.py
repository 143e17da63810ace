"""The one way spermtrack runs work in parallel: local worker processes, or a Dask cluster.

* :func:`map_tasks` -- ``[fn(task) for task in tasks]`` in order, over ``n_jobs`` local worker
  processes (``concurrent.futures`` with the *spawn* start method: no fork of a parent holding
  BLAS or OpenMP threads) or over a Dask cluster when ``scheduler`` is given. Each task carries
  its own data (a slice of the tracks), so a worker holds one partition, never the whole input,
  and at most ``2 x workers`` tasks are in flight (on Dask too: the next task is taken from
  the iterable only when one is done). The local processes are started on first
  use and kept for the next call (:func:`shutdown_pool` stops them; they end with the process).
* :func:`map_partitions` -- a per-track analysis (``casa``, ``classify``, ``estimate``, ...)
  run on groups of whole tracks and concatenated in input order: the result equals the
  one-process result because every track is computed on its own.
* :func:`map_track_partitions` -- the same over a file read partition by partition
  (:func:`spermtrack.io.iter_tracks`): memory of a few partitions, not of the file.
* :func:`one_thread` -- BLAS/OpenMP limited to one thread (small matrices, many processes),
  cheap enough to enter for every batch of tracks.
* :func:`n_workers` -- what ``n_jobs`` means everywhere: ``1`` this process, ``0``/``None``
  all cores available to the process, ``k`` at most ``k`` (never more than the work).

``scheduler`` is ``None`` (local), ``"local"`` (a temporary Dask ``LocalCluster`` on this
machine), a scheduler address such as ``"tcp://10.0.0.5:8786"`` (workers started with
``dask worker ADDRESS``), or a ``distributed.Client``. Dask needs the ``dask`` extra
(``pip install 'spermtrack[dask]'``).
"""
from __future__ import annotations

import os
import sys
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")

_CONTROLLER: Any = None
#: Fewest rows for which local worker processes are started (see :func:`parallel_worth_it`).
MIN_PARALLEL_ROWS = 50_000
#: Partitions per worker in :func:`map_partitions` (a Dask cluster counts as 2 workers at least).
PARTITIONS_PER_WORKER = 4


def n_workers(n_jobs: int | None, n_work: int | None = None) -> int:
    """Worker processes for ``n_jobs`` (1: this process; 0 or None: all available cores), at most ``n_work``."""
    if n_jobs is None or n_jobs <= 0:
        n_jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n = int(n_jobs)
    if n_work is not None:
        n = min(n, int(n_work))
    return max(1, n)


@contextmanager
def one_thread() -> Iterator[None]:
    """Limit BLAS and OpenMP to one thread inside the block.

    The thread-pool controller is built once per process (``threadpool_limits`` would rescan
    the loaded libraries each time, about 7 ms).
    """
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    with _CONTROLLER.limit(limits=1):
        yield


def _init_worker(parent_pid: int | None = None) -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if parent_pid is not None:  # workers exit when the process that started them dies (no orphans)
        from ._workers import watch_parent

        watch_parent(parent_pid)


def _dask_client(scheduler):
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("running on a Dask cluster needs the 'dask' extra: pip install 'spermtrack[dask]'") from None
    if isinstance(scheduler, Client):
        return scheduler, None
    if isinstance(scheduler, str) and scheduler.strip().lower() == "local":
        cluster = LocalCluster(n_workers=n_workers(0), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
        return client, lambda: (client.close(), cluster.close())
    client = Client(scheduler)
    return client, client.close


def map_tasks(fn: Callable[[T], R], tasks: Iterable[T], n_jobs: int | None = 1, scheduler=None,
              progress: Callable[[int, int], None] | None = None, total: int | None = None) -> list[R]:
    """``[fn(t) for t in tasks]``, in order, locally or on a Dask cluster.

    Parameters
    ----------
    fn : callable
        A module-level function (it is imported by name in the workers).
    tasks : iterable
        Arguments of ``fn``, one per call; each should carry the data it needs.
    n_jobs : int or None
        Local worker processes (see :func:`n_workers`); ignored when ``scheduler`` is given.
    scheduler : None, "local", str or distributed.Client
        Where to run (module docstring).
    progress : callable, optional
        ``progress(done, total)`` after each finished task.
    total : int, optional
        Number of tasks, when ``tasks`` is a generator: the local pool (or the Dask client) then
        takes each task from it only when a worker is free, so at most ``2 x workers`` tasks
        exist at a time.

    Returns
    -------
    list
        The results in the order of ``tasks``. An exception in a task is raised here.
    """
    if total is None:
        tasks = list(tasks)
        total = len(tasks)
    results: list[Any] = [None] * total
    if scheduler is not None:
        client, close = _dask_client(scheduler)
        try:
            _dask_map(client, fn, iter(tasks), results, progress)
        finally:
            if close is not None:
                close()
        return results
    jobs = n_workers(n_jobs, total)
    source = iter(tasks)
    if jobs <= 1:
        for i, task in enumerate(source):
            results[i] = fn(task)
            if progress is not None:
                progress(i + 1, total)
        return results
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    ex = _pool(jobs)
    pending: deque = deque(range(total))
    running: dict = {}
    done = 0
    try:
        while pending or running:
            while pending and len(running) < 2 * jobs:  # bounded: memory of a few tasks, not all
                running[ex.submit(fn, next(source))] = pending.popleft()
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                try:
                    results[running.pop(fut)] = fut.result()
                except BrokenProcessPool as exc:  # infrastructure, not a task: say what usually causes it
                    raise RuntimeError(
                        f"the local worker processes stopped ({exc}). Worker processes import the main script "
                        "again: a script that uses n_jobs > 1 must run its work under "
                        "`if __name__ == \"__main__\":` (or use n_jobs=1); out of memory is the other "
                        "usual cause") from exc
                done += 1
                if progress is not None:
                    progress(done, total)
    except BaseException:
        for fut in running:
            fut.cancel()
        if not isinstance(sys.exc_info()[1], Exception) or _broken(ex):
            shutdown_pool()  # interrupted or broken: no half-busy workers are kept
        raise
    return results


#: Tasks in flight per Dask worker (at least :data:`DASK_MIN_IN_FLIGHT` in all): the client holds
#: the data of that many tasks, not of all.
DASK_IN_FLIGHT_PER_WORKER = 2
DASK_MIN_IN_FLIGHT = 4


def _dask_map(client, fn: Callable[[Any], Any], source: Iterator[Any], results: list,
              progress: Callable[[int, int], None] | None) -> None:
    """``results[i] = fn(task_i)`` on a Dask cluster, taking each task from ``source`` only when a
    slot is free (at most ``DASK_IN_FLIGHT_PER_WORKER`` per worker in flight)."""
    from distributed import as_completed

    n_dask = len(client.scheduler_info().get("workers", {}))
    limit = max(DASK_IN_FLIGHT_PER_WORKER * n_dask, DASK_MIN_IN_FLIGHT)
    index: dict = {}
    flight = as_completed()

    def submit() -> bool:
        task = next(source, _NO_TASK)
        if task is _NO_TASK:
            return False
        # each task travels in an opaque box: Dask before 2024.12 reads a tuple whose first item is
        # callable as a task of its own and would call it with the rest as arguments
        fut = client.submit(_unbox_call, _Boxed(fn, task), pure=False)
        index[fut.key] = len(index)
        flight.add(fut)
        return True

    while len(index) < limit and submit():
        pass
    done = 0
    for fut in flight:
        results[index[fut.key]] = fut.result()
        fut.release()
        done += 1
        if progress is not None:
            progress(done, len(results))
        submit()


_NO_TASK = object()


def imap_completed(fn: Callable[[T], R], tasks: Sequence[T], n_jobs: int | None = None) -> Iterator[tuple[int, Any]]:
    """``(index, future)`` of each ``fn(task)`` as it finishes, on this process's worker pool.

    For work that records each result as soon as it arrives (a lookup-table build journals every
    point, so an interrupted build resumes). ``future.result()`` returns the value or raises the
    task's exception (``BrokenProcessPool`` when the workers stopped); the pool is dropped then.
    Unfinished tasks are cancelled when the caller stops iterating.
    """
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    ex = _pool(n_workers(n_jobs, len(tasks)))
    futures = {ex.submit(fn, t): i for i, t in enumerate(tasks)}
    try:
        for fut in as_completed(futures):
            if isinstance(fut.exception(), BrokenProcessPool):
                shutdown_pool()
            yield futures[fut], fut
    finally:
        for fut in futures:
            fut.cancel()


_POOL: tuple[int, Any] | None = None


def _broken(ex) -> bool:
    return bool(getattr(ex, "_broken", False))


def _pool(jobs: int):
    """This process's worker pool of ``jobs`` spawned processes, started once and reused."""
    global _POOL
    if _POOL is not None and (_POOL[0] != jobs or _broken(_POOL[1])):
        shutdown_pool()
    if _POOL is None:
        import atexit
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ex = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                 initargs=(os.getpid(),))
        _POOL = (jobs, ex)
        atexit.register(shutdown_pool)
    return _POOL[1]


def shutdown_pool() -> None:
    """Stop the local worker processes (they are otherwise kept for the next call until exit)."""
    global _POOL
    if _POOL is not None:
        _POOL[1].shutdown(wait=True, cancel_futures=True)
        _POOL = None


def partition_bounds(tracks, n_groups: int) -> list[tuple[int, int]]:
    """Row ranges ``(start, stop)`` of at most ``n_groups`` runs of whole tracks, in order.

    The cuts fall between tracks at about equal row counts (the table keeps each track's rows
    together).
    """
    import numpy as np

    tid = tracks.data["track_id"]
    if not len(tid):
        return []
    starts = np.flatnonzero(tid.ne(tid.shift()).to_numpy(bool))
    n_groups = max(1, min(int(n_groups), len(starts)))
    cut = np.searchsorted(starts, np.linspace(0, len(tid), n_groups + 1)[1:-1], side="left")
    bounds = np.unique(np.r_[0, starts[np.clip(cut, 0, len(starts) - 1)], len(tid)])
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def partition(tracks, start: int, stop: int):
    """The :class:`~spermtrack.Tracks` of rows ``start:stop`` (whole tracks), keeping the row numbers."""
    import pandas as pd

    from .tracks import Tracks

    data = tracks.data.iloc[start:stop]
    ids = set(pd.unique(data["track_id"]))
    cl = tracks.centreline
    part_cl = None if cl is None else cl[cl["track_id"].astype(str).isin(ids)]
    part = Tracks(data, tracks.meta, [p for p in tracks.problems if p.track_id in ids or p.track_id is None],
                  part_cl)
    part.data.index = data.index  # already in track order: keep the row numbers that messages cite
    return part


def partitions(tracks, n_groups: int) -> list:
    """``tracks`` cut into at most ``n_groups`` :class:`~spermtrack.Tracks` of whole tracks, in order."""
    return [partition(tracks, a, b) for a, b in partition_bounds(tracks, n_groups)]


def parallel_worth_it(tracks, n_jobs: int | None, scheduler=None) -> bool:
    """Whether :func:`map_partitions` should use workers: a scheduler, or ``n_jobs`` > 1 and enough rows.

    Below :data:`MIN_PARALLEL_ROWS` rows, starting worker processes (about a second each: they
    import the toolkit) costs more than it saves, so the work stays in this process.
    """
    if scheduler is not None:
        return True
    return n_workers(n_jobs, len(tracks)) > 1 and len(tracks.data) >= MIN_PARALLEL_ROWS


@dataclass(frozen=True)
class _Boxed:
    """A function and its one argument, sent to a Dask worker as one opaque object."""

    fn: Callable[[Any], Any]
    arg: Any


def _unbox_call(box: _Boxed) -> Any:
    return box.fn(box.arg)


def _run_partition(task: tuple) -> Any:
    fn, tracks, kwargs = task
    return fn(tracks, **kwargs)


def map_partitions(fn: Callable[..., Any], tracks, n_jobs: int | None = 1, scheduler=None,
                   partition_rows: int = 2_000_000, progress: Callable[[int, int], None] | None = None,
                   **kwargs) -> Any:
    """``fn(tracks, **kwargs)`` computed on groups of whole tracks and concatenated in input order.

    For per-track analyses whose rows do not depend on the other tracks (``casa``,
    ``classify``, ``estimate``, ``analyze``). The partitions hold about ``partition_rows`` rows
    (at least :data:`PARTITIONS_PER_WORKER` per worker). Without a ``scheduler``, and with
    ``n_jobs=1`` or fewer than :data:`MIN_PARALLEL_ROWS` rows, this is ``fn(tracks)``.
    ``progress(n_tracks_done, n_tracks)`` is called after each partition.

    Returns
    -------
    pandas.DataFrame
        The concatenated result with the ``attrs`` of the first partition (a tuple of such
        tables when ``fn`` returns a tuple).
    """
    workers = n_workers(n_jobs) if scheduler is None else None
    if not parallel_worth_it(tracks, n_jobs, scheduler):
        return fn(tracks, **kwargs) if progress is None else fn(tracks, progress=progress, **kwargs)
    # a few partitions per worker keep them evenly busy; large inputs: partitions of bounded size
    n_groups = max(-(-len(tracks.data) // max(1, partition_rows)), PARTITIONS_PER_WORKER * (workers or 2))
    bounds = partition_bounds(tracks, n_groups)
    n_tracks = len(tracks)

    def tell(done: int, total: int) -> None:  # tracks done, approximately (parts finish in any order)
        if progress is not None:
            progress(n_tracks if done == total else n_tracks * done // total, n_tracks)

    # parts are cut when a worker is free: at most 2 x workers copies exist at a time
    parts = map_tasks(_run_partition, ((fn, partition(tracks, a, b), kwargs) for a, b in bounds), n_jobs=workers,
                      scheduler=scheduler, progress=tell, total=len(bounds))
    if not parts:
        return fn(tracks, **kwargs)
    return _joined(parts, in_order=True)


def partitions_in_workers(parts, n_jobs: int | None, scheduler=None) -> bool:
    """Whether :func:`map_track_partitions` uses workers for ``parts``: a scheduler, or ``n_jobs``
    and the number of partitions allow more than one local worker."""
    return scheduler is not None or n_workers(n_jobs, len(parts)) > 1


def map_track_partitions(fn: Callable[..., Any], parts, n_jobs: int | None = 1, scheduler=None,
                         progress: Callable[[int, int], None] | None = None, local_kwargs: dict | None = None,
                         **kwargs) -> tuple[Any, list]:
    """A per-track analysis of a file read partition by partition (:func:`spermtrack.io.iter_tracks`).

    ``fn(partition, **kwargs)`` (``analyze``, ``casa``, ``classify``, ``estimate``: any function
    whose row for a track depends on that track alone) for every partition, in this process or,
    with ``n_jobs`` > 1, in worker processes that each take the next partition when free (at
    most two partitions per worker are held at a time: the memory of a few partitions, not of
    the file); on a Dask cluster (``scheduler``) likewise, at most
    :data:`DASK_IN_FLIGHT_PER_WORKER` per Dask worker (at least :data:`DASK_MIN_IN_FLIGHT`). The tables are
    concatenated as one call over the whole file would give them.

    Parameters
    ----------
    fn : callable
        A module-level function (imported by name in the workers) taking a
        :class:`~spermtrack.Tracks` and keyword arguments (and ``progress``, if it reports
        progress within a partition).
    parts : TrackPartitions
        From :func:`spermtrack.io.iter_tracks` (any iterable of :class:`~spermtrack.Tracks`
        with ``len()`` works).
    n_jobs, scheduler
        Worker processes or a Dask cluster (module docstring).
    progress : callable, optional
        ``progress(tracks_done, n_tracks)``.
    local_kwargs : dict, optional
        Further arguments of ``fn`` used only in this process (e.g. ``analyze``'s ``stage``).
    **kwargs
        The arguments of ``fn`` for every partition.

    Returns
    -------
    (table, problems)
        The concatenated table (tracks in id order, as ``fn`` of the whole file gives them) and
        the import problems: ``parts.problems``, then each partition's. When ``fn`` returns a
        tuple of tables, ``table`` is the tuple of their concatenations.
    """
    problems = list(getattr(parts, "problems", []))
    n_tracks = getattr(parts, "n_tracks", None)
    n_parts = len(parts)
    tables: list = []
    if not partitions_in_workers(parts, n_jobs, scheduler):
        import inspect

        takes_progress = "progress" in inspect.signature(fn).parameters
        done = 0
        for part in parts:
            problems.extend(part.problems)
            total = n_tracks or len(part)

            def tell(d: int, _t: int, base: int = done, total: int = total) -> None:
                if progress is not None:
                    progress(base + d, total)

            extra = {k: v for k, v in (local_kwargs or {}).items() if v is not None}
            if progress is not None and takes_progress:
                extra["progress"] = tell
            tables.append(fn(part, **extra, **kwargs))
            if progress is not None and not takes_progress:
                tell(len(part), total)
            done += len(part)
    else:
        def tasks():
            for part in parts:
                problems.extend(part.problems)
                yield fn, part, kwargs

        def told(d: int, total: int) -> None:
            if progress is not None and n_tracks:
                progress(n_tracks if d == total else n_tracks * d // total, n_tracks)

        tables = map_tasks(_run_partition, tasks(), n_jobs=n_jobs, scheduler=scheduler, progress=told, total=n_parts)
    if not tables:
        return fn(_empty_tracks(getattr(parts, "meta", {})), **kwargs), problems
    return _joined(tables, getattr(parts, "in_order", True)), problems


def _joined(tables: list, in_order: bool):
    """The partitions' tables as one (a tuple of tables when each partition gives several)."""
    if isinstance(tables[0], tuple):  # e.g. observables and inference
        return tuple(_joined(list(t), in_order) for t in zip(*tables))
    table = concat_parts(tables)
    if not in_order:  # the order of fn() of the whole file: by track id (stable: rows of a track keep theirs)
        attrs = table.attrs
        table = table.sort_values("track_id", kind="stable").reset_index(drop=True)
        table.attrs = attrs
    return table


def _empty_tracks(meta: dict):
    import pandas as pd

    from .tracks import Tracks

    return Tracks(pd.DataFrame({"track_id": pd.Series([], dtype="str"), "t": [], "x": [], "y": []}), dict(meta))


def concat_parts(parts: list):
    """Result tables of consecutive partitions as one table, typed as one call over all rows would be.

    A column that is all missing in one part (e.g. no estimated beat frequency there) gets a
    different type from pandas; such columns are re-inferred over all rows. ``attrs`` come from
    the first part.
    """
    import pandas as pd

    out = pd.concat(parts, ignore_index=True)
    # the types from each part's dtypes: selecting a column of a table with attrs deep-copies them
    types = [{c: str(t) for c, t in p.dtypes.items()} for p in parts]
    for c in out.columns:
        if len({t[c] for t in types if c in t}) > 1:
            out[c] = pd.Series(out[c].astype(object).tolist(), index=out.index, name=c)
    out.attrs = dict(parts[0].attrs)
    return out
