"""Documented input limits, in one place: file kinds, sizes, JSON nesting, value magnitudes.

Every importer and the LUT store check their input against these before using it, so a
hostile or broken file ends in a clear error (or a per-row problem) instead of a hang, a
crash deep inside NumPy, or memory exhaustion.

=========================  ==================  ===============================================
limit                      value               what happens beyond it
=========================  ==================  ===============================================
input kind                 regular file        FIFO, socket, device, directory: refused
sidecar / LUT JSON size    16 MiB              refused (``ValueError``)
JSON nesting depth         64 levels           refused (``ValueError``)
``.mat`` decompressed      1 GiB (all vars)    refused before anything is decompressed
``|x|, |y|, |z|``          1e12 um (1000 km)   cell reported ``out_of_limits``, treated as empty
``|t|``                    1e15 s              cell reported ``out_of_limits``, treated as empty
=========================  ==================  ===============================================

The value limits are numeric-safety bounds, not physics: beyond them squares and products of
positions overflow double precision in the analyses.
"""
from __future__ import annotations

import json
import math
import re
import stat
from pathlib import Path

import numpy as np

MAX_JSON_BYTES = 16 * 2**20
MAX_JSON_DEPTH = 64
MAX_MAT_BYTES = 2**30
#: largest accepted magnitude per canonical column (um for positions, s for time) after unit conversion
MAX_ABS_VALUE = {"x": 1e12, "y": 1e12, "z": 1e12, "t": 1e15}

_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)


def check_regular_file(path: str | Path, what: str = "input") -> Path:
    """``path`` if it is an existing regular file, else a clear error (never opens a FIFO).

    Raises
    ------
    FileNotFoundError
        No such file.
    IsADirectoryError
        A directory.
    ValueError
        A FIFO, socket or device (reading it could block forever).
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such file") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot access the {what} ({exc.strerror or exc})") from None
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(f"{path}: is a directory, not a {what} file")
    if not stat.S_ISREG(mode):
        kind = "FIFO (named pipe)" if stat.S_ISFIFO(mode) else "socket" if stat.S_ISSOCK(mode) else "device"
        raise ValueError(f"{path}: is a {kind}, not a regular file; copy the data to a file first")
    return path


def json_depth(text: str) -> int:
    """Deepest nesting of arrays/objects in a JSON text (brackets inside strings ignored)."""
    bare = _JSON_STRING.sub('""', text).encode("utf-8", "surrogatepass")
    b = np.frombuffer(bare, np.uint8)
    step = np.isin(b, (ord("["), ord("{"))).astype(np.int64) - np.isin(b, (ord("]"), ord("}")))
    return int(np.cumsum(step).max(initial=0))


def loads_json(text: str | bytes, where: str) -> object:
    """Parse JSON text within :data:`MAX_JSON_BYTES` and :data:`MAX_JSON_DEPTH`.

    The non-standard tokens ``NaN`` and ``Infinity`` (written by older tools) are read as
    floats; the checks of each value reject them where a finite number is needed. ``where``
    (a file name) starts every message.

    Raises
    ------
    ValueError
        Too large, too deep, or not JSON.
    """
    if isinstance(text, bytes):
        if len(text) > MAX_JSON_BYTES:
            raise ValueError(f"{where}: JSON of {len(text)} bytes exceeds the limit of {MAX_JSON_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{where}: JSON is not UTF-8 text ({exc})") from None
    if len(text) > MAX_JSON_BYTES:
        raise ValueError(f"{where}: JSON of {len(text)} characters exceeds the limit of {MAX_JSON_BYTES}")
    depth = json_depth(text)
    if depth > MAX_JSON_DEPTH:
        raise ValueError(f"{where}: JSON nested {depth} levels deep; the limit is {MAX_JSON_DEPTH}")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: not valid JSON ({exc})") from None
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise ValueError(f"{where}: JSON nested too deeply") from None


def read_json(path: str | Path, what: str = "JSON") -> object:
    """:func:`loads_json` of a regular file of at most :data:`MAX_JSON_BYTES`."""
    path = check_regular_file(path, what)
    size = path.stat().st_size
    if size > MAX_JSON_BYTES:
        raise ValueError(f"{path}: {what} of {size} bytes exceeds the limit of {MAX_JSON_BYTES} bytes")
    return loads_json(path.read_bytes(), str(path))


def positive_finite(value, name: str, where: str = "", *, allow_none: bool = True) -> float | None:
    """``float(value)`` when it is a finite number > 0 (``None`` passes when allowed), else ``ValueError``.

    Used for frame rates, pixel sizes, beat frequencies and frame intervals.
    """
    if value is None and allow_none:
        return None
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if ok:
        v = float(value)
        if math.isfinite(v) and v > 0:
            return v
    raise ValueError(f"{where}{name} must be a finite number > 0, got {value!r}")
