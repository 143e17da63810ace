"""Keep freed memory in the process instead of returning it to the system (glibc malloc).

The solver's numpy temporaries are 0.1-9 MB arrays made and freed many times per lookup-table
point.  With glibc's default, adaptive thresholds such arrays are mapped fresh from the system
(or the heap top is trimmed and grown again) on most allocations, and every first touch of a
page is a page fault: at the default resolution that was about 10 ms of a 60-70 ms LUT point.
:func:`keep_freed_memory` raises the two thresholds once per process, so freed blocks are
reused.  It changes no result, only where memory comes from; the price is that up to
``trim_mb`` of freed memory stays with the process.  It is called by the lookup-table point
function (:func:`spermtrack.lut.point.simulate_point`, once per worker process) and by
``python -m sim.bench``; elsewhere it is opt-in.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD = -1  # glibc <malloc.h>
_M_MMAP_THRESHOLD = -3
_DONE: list[bool] = []


def keep_freed_memory(trim_mb: int = 128, mmap_mb: int = 32) -> bool:
    """Set glibc's trim threshold to ``trim_mb`` and its mmap threshold to ``mmap_mb`` (MiB).

    Parameters
    ----------
    trim_mb : int
        Freed memory at the top of the heap kept before any is returned to the system [MiB].
    mmap_mb : int
        Allocations at least this large are mapped directly from the system [MiB]; glibc's
        largest allowed value on 64-bit systems is 32.

    Returns
    -------
    bool
        True when the thresholds are set (now or by an earlier call), False where the C library
        is not glibc (nothing is changed there).
    """
    if _DONE:
        return _DONE[0]
    ok = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            mallopt = libc.mallopt
        except (OSError, AttributeError):  # pragma: no cover - not glibc
            mallopt = None
        if mallopt is not None:
            mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
            ok = bool(mallopt(_M_TRIM_THRESHOLD, int(trim_mb) << 20)) and bool(
                mallopt(_M_MMAP_THRESHOLD, int(mmap_mb) << 20))
    _DONE.append(ok)
    return ok
