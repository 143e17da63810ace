"""Worker processes that die with their parent.

A worker of a process pool that outlives its parent (the parent was killed with SIGKILL, or
crashed) would keep computing and hold memory and cores: an orphan. :func:`watch_parent`, given
as a pool's ``initializer`` with ``initargs=(os.getpid(),)``, starts a daemon thread in the
worker that checks every :data:`POLL_S` seconds whether the parent is still the process that
started it; when it is not, the worker exits at once (``os._exit``; nothing of its work is
needed, the parent's journal or results are the record).

Works with ``fork``, ``spawn`` and ``forkserver`` pools on POSIX systems (parent id from
``os.getppid``); elsewhere it does nothing.
"""
from __future__ import annotations

import os
import threading
import time

#: seconds between two checks of the parent process
POLL_S = 0.5
#: exit status of a worker that found its parent gone
ORPHAN_EXIT = 70


def _watch(parent_pid: int, poll_s: float) -> None:
    while True:
        if os.getppid() != parent_pid:
            os._exit(ORPHAN_EXIT)
        time.sleep(poll_s)


def watch_parent(parent_pid: int, poll_s: float = POLL_S) -> None:
    """Pool initializer: exit this worker as soon as ``parent_pid`` is no longer its parent."""
    if os.name != "posix":  # pragma: no cover - depends on the platform
        return
    if os.getppid() != parent_pid:
        os._exit(ORPHAN_EXIT)
    threading.Thread(target=_watch, args=(parent_pid, poll_s), name="watch-parent", daemon=True).start()
