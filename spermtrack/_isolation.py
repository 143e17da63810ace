"""Per-track isolation: an exception while analysing one track becomes that track's status.

The analysis drivers (observables, CASA, path modes) work on many tracks at once, often in
batches of equal-length tracks. A numerical failure on one track (an SVD that does not
converge on coordinates near 1e300, an index error on a degenerate beat frequency) must not
cost the other tracks their results. The helpers here give every driver the same rule:

* :func:`map_isolated` runs a per-track function on each item; an item whose call raises gets
  ``on_error(item, exc)`` in its place.
* :func:`batch_isolated` runs a batched function on a list of items; when the batch raises,
  every item is run again alone, so only the items that fail on their own get
  ``on_error(item, exc)``.
* :func:`failure_status` is the one wording of such a status: ``"failed: LinAlgError: SVD
  did not converge"`` (exception type and first line of its message).

Only :class:`Exception` is caught: ``KeyboardInterrupt`` and ``SystemExit`` still stop the run.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: longest exception message kept in a status (the rest is cut, marked with "...")
MAX_MESSAGE = 300


def failure_status(exc: BaseException, prefix: str = "failed") -> str:
    """``"failed: <ExceptionType>: <first line of the message>"`` for a per-track status column."""
    lines = str(exc).strip().splitlines()
    msg = lines[0] if lines else ""
    if len(msg) > MAX_MESSAGE:
        msg = msg[:MAX_MESSAGE] + "..."
    return f"{prefix}: {type(exc).__name__}" + (f": {msg}" if msg else "")


def map_isolated(fn: Callable[[T], R], items: Sequence[T], on_error: Callable[[T, Exception], R]) -> list[R]:
    """``[fn(item) for item in items]``, with ``on_error(item, exc)`` for each item whose call raises."""
    out: list[R] = []
    for item in items:
        try:
            out.append(fn(item))
        except Exception as exc:
            out.append(on_error(item, exc))
    return out


def batch_isolated(fn: Callable[[Any], Sequence[R]], items: Any, on_error: Callable[[Any, Exception], R]) -> list[R]:
    """``fn(items)`` (one result per item); if it raises, each item alone, failures via ``on_error``.

    ``items`` must support slicing (list, tuple, NumPy array, range); ``fn`` must return one
    result per item, in order. A batch that succeeds costs nothing extra; a failing batch of
    ``n`` items costs ``n`` single-item calls.
    """
    try:
        out = list(fn(items))
    except Exception as exc:
        if len(items) == 1:
            return [on_error(items[0], exc)]
        return [r for i in range(len(items)) for r in batch_isolated(fn, items[i:i + 1], on_error)]
    if len(out) != len(items):
        raise RuntimeError(f"batched function returned {len(out)} results for {len(items)} items")
    return out
