"""Inputs of the track-reading commands: files, directories and globs -> Tracks, one per file.

* :func:`resolve_inputs` expands the command line (a directory: its track files; a glob:
  its matches; a SpermQ-MF export: once, by its ``*_coordX.txt``), keeps each file once and
  exits 2 when nothing is left.
* :func:`read_input` reads one file with the import options; the beat frequency override
  and ``--units`` apply to every format (a canonical file keeps its sidecar).
* :func:`each_input` reads them one by one, reporting an unreadable file on stderr and going
  on with the others (the command then exits 1).
* :func:`stream_input`: a canonical file of at least :data:`STREAM_MIN_BYTES` as partitions of
  whole tracks read one at a time (:func:`spermtrack.io.iter_tracks`), for the commands that
  work track by track (``analyze``, ``convert``).
"""
from __future__ import annotations

import contextlib
import glob
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import typer

from ._app import EXIT_PROBLEMS, EXIT_USAGE, fail, say

#: Suffixes a directory is searched for (sidecars and centrelines are parts of their table).
TRACK_SUFFIXES = (".csv", ".tsv", ".txt", ".parquet", ".pq", ".xml", ".mat")
_SPERMQ = re.compile(r"_coord[XYZ]\.txt$", re.IGNORECASE)
_GLOB = re.compile(r"[*?\[]")
#: Canonical files at least this large (bytes) are read partition by partition by ``analyze`` and
#: ``convert`` (about 2 x 10^6 rows of Parquet, 10^6 of CSV): memory of one partition.
STREAM_MIN_BYTES = 128 * 2**20
#: Rows per partition of a streamed file.
STREAM_ROWS = 500_000


def _is_part(path: Path) -> bool:
    name = path.name.lower()
    return name.endswith((".meta.json", ".centreline.parquet")) or name.startswith(".")


def _from_directory(d: Path) -> list[Path]:
    found = []
    for p in sorted(d.iterdir()):
        if not p.is_file() or _is_part(p) or p.suffix.lower() not in TRACK_SUFFIXES:
            continue
        if p.suffix.lower() == ".txt" and not _SPERMQ.search(p.name):
            continue  # text files in a directory: only SpermQ-MF exports
        found.append(p)
    return found


def _spermq_key(path: Path) -> Path | None:
    """The common prefix of a SpermQ-MF set (``dir/name``), or None for other files."""
    if _SPERMQ.search(path.name):
        return path.with_name(_SPERMQ.sub("", path.name))
    return None


def resolve_inputs(items: list[Path]) -> list[Path]:
    """Files named by ``items`` (files, directories, globs), each file and SpermQ-MF set once.

    Raises ``typer.Exit(2)`` (one line on stderr) when an item matches nothing.
    """
    out: list[Path] = []
    seen: set[Path] = set()
    for item in items:
        text = str(item)
        if item.is_dir():
            matches = _from_directory(item)
            if not matches:
                raise fail(f"{item}: directory holds no track files ({', '.join(TRACK_SUFFIXES)})")
        elif item.exists():
            if not item.is_file():  # a FIFO or device would block or never end
                raise fail(f"{item}: not a regular file")
            matches = [item]
        elif _GLOB.search(text):
            matches = [Path(p) for p in sorted(glob.glob(text)) if Path(p).is_file() and not _is_part(Path(p))]
            if not matches:
                raise fail(f"{item}: no file matches this pattern")
        else:
            raise fail(f"{item}: no such file")
        for p in matches:
            key = _spermq_key(p)
            ident = (key or p).resolve()
            if ident in seen:
                continue
            seen.add(ident)
            if key is not None:  # the set is read from its X file
                x = key.with_name(key.name + "_coordX.txt")
                p = x if x.exists() else p
            out.append(p)
    return out


def input_files(path: Path) -> list[Path]:
    """Every file on disk that reading ``path`` uses (table, sidecar, centreline, SpermQ-MF set)."""
    files = [path, path.with_name(path.name + ".meta.json"), path.with_name(path.name + ".centreline.parquet")]
    key = _spermq_key(path)
    if key is not None:
        files += [key.with_name(f"{key.name}_coord{a}{path.suffix}") for a in "XYZ"]
        files += [key.with_name(f"{key.name}_coord{a.lower()}{path.suffix}") for a in "XYZ"]
    return [f for f in files if f.exists()]


def source_names(paths: list[Path]) -> list[str]:
    """A short name per input for files written per source: the file's stem (a SpermQ-MF set's
    common prefix, ``sample`` for ``sample_coordX.txt``), led by its folders where two stems are alike.

    The names are distinct and safe as file names and entity-path parts (``[A-Za-z0-9._-]``).
    """
    def safe(text: str) -> str:
        return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "input"

    stems = [(_spermq_key(p) or p.with_suffix("")).name for p in paths]
    parts = [list(p.resolve().parent.parts) for p in paths]
    names = [safe(s) for s in stems]
    depth = 0
    while len(set(names)) < len(names) and depth < max((len(q) for q in parts), default=0):
        depth += 1
        names = [safe("_".join(q[len(q) - depth:] + [s])) if names.count(n) > 1 else n
                 for q, s, n in zip(parts, stems, names)]
    if len(set(names)) < len(names):  # the same name at every depth: number them
        names = [f"{n}_{i + 1}" for i, n in enumerate(names)]
    return names


def _format_of(path: Path, fmt: str) -> str:
    from ..io import detect_format

    return detect_format(path) if fmt == "auto" else fmt


def read_input(path: Path, format: str = "auto", conditioning: Any = None, species: Any = None,
               beat_band: tuple[float, float] | None = None, **options: Any):
    """Read one track file with the import options; the beat frequency override applies to any format.

    ``beat_frequency_hz`` goes to the importers that use it (SpermQ-MF: its xi1 window) and into
    the metadata of every other. ``conditioning``: settings, True, None (off) or ``"auto"`` (on
    for SpermQ-MF exports); it runs after the overrides (a cutoff in beats needs the beat).
    ``species``: a preset (its name goes into the metadata, which CASA reads); ``beat_band``: the
    beat search band [Hz] (metadata ``beat_band_hz``; the SpermQ-MF importer's ``band_hz``). A canonical file given ``--units``/``--map``/... is read as a
    generic table (to remap or convert) but keeps its sidecar's fps, beat frequency and
    flagellum length; ``--units`` equal to the file's own unit changes nothing.
    """
    from ..io import read_tracks
    from ..io.canonical import read_sidecar

    fmt = _format_of(path, getattr(format, "value", format))
    options = dict(options)
    beat = options.pop("beat_frequency_hz", None)
    if fmt != "spermq-mf":  # the head axis of a centreline import; other formats carry their orientation
        options.pop("axis_fit", None)
    if fmt == "spermq-mf" and beat is not None:
        options["beat_frequency_hz"] = beat
    if fmt == "spermq-mf" and beat_band is not None:
        options["band_hz"] = beat_band  # the importer measures the beat in this band
    notes: list[str] = []
    if fmt == "canonical":
        try:
            meta = read_sidecar(path, [])
        except ValueError:  # the canonical reader reports it
            meta = {}
        meta = meta if isinstance(meta, dict) else {}
        units = meta.get("units")
        own_unit = units.get("length", "um") if isinstance(units, dict) else "um"
        if options.get("units") == own_unit and not options.get("pixel_size_um"):
            options.pop("units")
        extra = set(options) - {"head_axis_forward", "fps"}
        if extra and format == "auto":
            tracks = read_tracks(path, format="generic", **options)
            kept = {k: meta[k] for k in ("fps", "beat_frequency_hz", "flagellum_length_um")
                    if k in meta and k not in options}
            tracks.meta.update(kept)
            if kept:
                notes.append(f"read as a generic table for {', '.join('--' + k.replace('_', '-') for k in sorted(extra))}; "
                             f"kept from its sidecar: {', '.join(f'{k}={v}' for k, v in kept.items())}")
        else:
            tracks = read_tracks(path, format=fmt, **options)
    else:
        tracks = read_tracks(path, format=fmt, **options)
    _overrides(tracks.meta, beat, species, beat_band)
    for n in notes:
        say(f"note: {path}: {n}")
    if conditioning == "auto":
        conditioning = True if fmt == "spermq-mf" else None
    if conditioning is not None:
        from ..conditioning import ConditioningSettings, condition

        tracks = condition(tracks, ConditioningSettings.coerce(conditioning))
    return tracks


def _overrides(meta: dict, beat: float | None, species: Any, beat_band: tuple[float, float] | None) -> None:
    """The command line's beat frequency, species and beat band, into the metadata."""
    if beat is not None:
        meta["beat_frequency_hz"] = float(beat)
    if species is not None and species.name in ("human", "sea_urchin"):
        meta["species"] = species.name  # the presets travel in the metadata
    if beat_band is not None:
        meta["beat_band_hz"] = [float(beat_band[0]), float(beat_band[1])]


def stream_input(path: Path, format: str = "auto", conditioning: Any = None, species: Any = None,
                 beat_band: tuple[float, float] | None = None, need_fps: bool = True, **options: Any):
    """A large canonical file as streamed partitions (:func:`spermtrack.io.iter_tracks`), or None.

    None (read the file whole with :func:`read_input`) when the file is smaller than
    :data:`STREAM_MIN_BYTES`, not canonical, given options that remap or convert it or
    conditioning, when its tracks are not in id order (as :func:`~spermtrack.io.write_tracks`
    writes them: the analyses cite rows of the table sorted by track), or, with ``need_fps``,
    when no sampling rate is known (sidecar or ``--fps``: the whole file's timestamps would be
    needed to derive one). A file whose tracks' rows are not together is read whole and cut
    (``parts.streamed`` is False). Each partition gets the metadata overrides of :func:`read_input`.
    """
    import dataclasses

    from ..io import iter_tracks
    from ..io.canonical import read_sidecar

    fmt = _format_of(path, getattr(format, "value", format))
    options = dict(options)
    beat = options.pop("beat_frequency_hz", None)
    options.pop("axis_fit", None)  # centreline imports only
    if (fmt != "canonical" or conditioning not in (None, "auto") or path.stat().st_size < STREAM_MIN_BYTES
            or set(options) - {"head_axis_forward", "fps"}):
        return None
    try:
        meta = read_sidecar(path, [])
    except ValueError:
        return None
    if need_fps and not (options.get("fps") or meta.get("fps")):
        return None
    parts = iter_tracks(path, STREAM_ROWS, format="canonical", **options)
    if not parts.in_order:
        return None
    _overrides(parts.meta, beat, species, beat_band)
    reader = parts._reader

    def with_overrides():
        for part in reader():
            _overrides(part.meta, beat, species, beat_band)
            yield part

    return dataclasses.replace(parts, _reader=with_overrides)


def load_tracks(path: Path, format: str = "auto", **options: Any):
    """Read a track file or exit 2 with one line naming it."""
    try:
        return read_input(path, format=format, **options)
    except Exception as exc:
        text = str(exc)
        raise fail(text if str(path) in text else f"{path}: {text}")


@dataclass
class Inputs:
    """The files of one command run and how reading them went."""

    files: list[Path]
    failed: dict[Path, str] = field(default_factory=dict)

    @property
    def batch(self) -> bool:
        return len(self.files) > 1

    @property
    def exit_code(self) -> int:
        """0, 1 when some file could not be read, 2 when none could."""
        if not self.failed:
            return 0
        return EXIT_USAGE if len(self.failed) == len(self.files) else EXIT_PROBLEMS

    def all_inputs(self) -> list[Path]:
        return [f for p in self.files for f in input_files(p)]

    def skip(self, path: Path, text: str) -> None:
        """An input that cannot be used: with several, report it on stderr and record it (exit 1
        later); with one, exit 2 at once with ``text``."""
        if not self.batch:
            raise fail(text)
        say(f"error: {text} (file skipped)")
        self.failed[path] = text


def streamed(tracks: Any) -> bool:
    """Whether ``tracks`` from :func:`each_input` are the partitions of a large file (:func:`stream_input`)."""
    from ..io import TrackPartitions

    return isinstance(tracks, TrackPartitions)


def count_tracks(tracks: Any) -> int:
    """Tracks of an input from :func:`each_input`, whole or streamed."""
    return tracks.n_tracks if streamed(tracks) else len(tracks)


def partitions_note(tracks: Any) -> str:
    """``" (read in N partitions)"`` for a streamed input (the summary line says so), else ``""``."""
    return f" (read in {len(tracks)} partitions)" if streamed(tracks) else ""


def each_input(inputs: Inputs, format: str = "auto", stream: bool = False,
               **options: Any) -> Iterator[tuple[Path, Any]]:
    """``(path, tracks)`` for every readable input; unreadable ones are reported and skipped.

    A single unreadable input exits 2 at once (nothing else to do). With ``stream``, a large
    canonical file comes as :class:`~spermtrack.io.TrackPartitions` (:func:`stream_input`;
    ``need_fps=False`` streams it even when no sampling rate is known, as ``convert`` may).
    """
    need_fps = options.pop("need_fps", True)
    for path in inputs.files:
        try:
            parts = stream_input(path, format=format, need_fps=need_fps, **options) if stream else None
            if parts is not None:
                yield path, parts
                continue
            tracks = read_input(path, format=format, **options)
        except Exception as exc:
            text = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
            inputs.skip(path, text)
            continue
        if len(tracks) == 0:  # e.g. a header-only file: nothing to analyse
            text = f"{path}: no tracks (no row with a usable track_id, time and position)"
            inputs.skip(path, text)
            continue
        yield path, tracks


def start(files: list[Path], format: Any = "auto", output: Path | None = None,
          suffixes: tuple[str, ...] | None = None, **read_options: Any) -> tuple[Inputs, dict]:
    """Resolve the inputs, check ``-o`` against all of them (exit 2 before any work).

    Returns the inputs and the keyword arguments for :func:`each_input`.
    """
    from ._output import TABLE_SUFFIXES, check_output

    inputs = Inputs(resolve_inputs(files))
    check_output(output, inputs.all_inputs(), suffixes or TABLE_SUFFIXES)
    return inputs, {"format": getattr(format, "value", format), **read_options}


def with_source(frames: list[tuple[Path, Any]]):
    """One table from per-file tables with a ``source`` column (the file) last; units merged."""
    import pandas as pd

    units: dict = {}
    parts = []
    for path, df in frames:
        units.update(df.attrs.get("units", {}))
        parts.append(df.assign(source=str(path)))
    if not parts:
        return pd.DataFrame({"source": []})
    out = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    out.attrs["units"] = units
    return out


@contextlib.contextmanager
def guarded(inputs: Inputs, path: Path) -> Iterator[None]:
    """Analysis of one file of a batch: an unexpected error skips that file (reported, exit 1).

    With a single input the error goes on to the command-line boundary (one line, exit 2).
    """
    try:
        yield
    except typer.Exit:
        raise
    except Exception as exc:
        if not inputs.batch:
            raise
        text = f"{path}: {type(exc).__name__}: {exc}"
        say(f"error: {text} (file skipped)")
        inputs.failed[path] = text
