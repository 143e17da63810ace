"""One progress display on stderr: per file (``2/5 name``) and per stage of the analysis.

Stages that report progress (``progress(done, total)``) show a bar with counts; stages that do
not (``stage(name)`` only) show a moving bar and the number of tracks they work on, never a
bar stuck at ``0/N``. Nothing is drawn when stderr is not a terminal.
"""
from __future__ import annotations

from types import TracebackType

from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from ._app import err_console, safe


class StageProgress:
    """Context manager; ``start_file`` per input, then the API's ``stage``/``progress`` callbacks."""

    def __init__(self, n_files: int) -> None:
        self.n_files = n_files
        self.i = 0
        self.file = ""
        self.n_tracks = 0
        self._bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[count]}"),
                             TimeElapsedColumn(), console=err_console, transient=True,
                             disable=not err_console.is_terminal)
        self._task: TaskID | None = None

    def __enter__(self) -> StageProgress:
        self._bar.__enter__()
        self._task = self._bar.add_task("", total=None, count="")
        return self

    def __exit__(self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self._bar.__exit__(et, e, tb)

    def _label(self, stage: str) -> str:
        where = f"{self.i}/{self.n_files} {safe(self.file)}: " if self.n_files > 1 else ""
        return f"{where}{stage}"

    def start_file(self, name: str, n_tracks: int, first_stage: str = "reading") -> None:
        self.i += 1
        self.file, self.n_tracks = name, n_tracks
        self.stage(first_stage)

    def stage(self, name: str) -> None:
        """A stage without counts of its own: moving bar, '<n> tracks'."""
        assert self._task is not None
        self._bar.update(self._task, description=self._label(name), total=None, completed=0,
                         count=f"{self.n_tracks} tracks")

    def progress(self, done: int, total: int) -> None:
        assert self._task is not None
        self._bar.update(self._task, total=total, completed=done, count=f"{done}/{total}")
