"""MATLAB ``.mat`` files (v4 to v7, via ``scipy.io.loadmat``) with a variable mapping.

Variables (found case-insensitively by the names in :data:`MAT_NAMES`, or mapped with
``map={"x": "headX", "tangent": "T", ...}``):

* positions: ``x``, ``y``, ``z`` vectors, or ``position`` an ``(n, 2|3)`` matrix;
* time: ``t`` vector, or ``frame`` vector with ``fps``;
* ``track_id``: a vector (numbers or a cell array of strings); absent: one track;
* orientation, each ``(n, 3)``: ``tangent`` (head axis xi3, pointing from the head towards the
  flagellum; use ``head_axis_forward`` if yours points forward), ``normal`` (xi1, in the beat
  plane) and optionally ``binormal`` (xi2 = xi3 x xi1, used to check right-handedness); or
  ``e3``/``e1`` the same; or ``quaternion`` ``(n, 4)`` scalar first.

MATLAB v7.3 files are HDF5 and are not read (clear error; save with ``-v7`` or export CSV).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..limits import MAX_MAT_BYTES, check_regular_file
from ..orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS
from ..problems import Problem
from ..tracks import Tracks
from .finalize import finalize_tracks

MAT_NAMES = {
    "track_id": ["track_id", "track", "trackid", "id", "cell"],
    "t": ["t", "time"],
    "frame": ["frame", "frames"],
    "x": ["x", "headx", "x_um"], "y": ["y", "heady", "y_um"], "z": ["z", "headz", "z_um"],
    "position": ["position", "pos", "xyz", "head_position", "r"],
    "tangent": ["tangent", "t_vec", "tvec", "e3", "xi3"],
    "normal": ["normal", "n_vec", "nvec", "e1", "xi1"],
    "binormal": ["binormal", "b_vec", "bvec", "e2", "xi2"],
    "quaternion": ["quaternion", "quat", "q"],
}


def mat_decompressed_bytes(path: Path, stop_after: int | None = None) -> int:
    """Bytes a MATLAB v5/v7 file holds once its compressed variables are expanded.

    Streams each compressed element through zlib in 1 MiB pieces (bounded memory), stopping
    early once ``stop_after`` is exceeded. v4 files (no compression) count their file size.
    """
    import struct
    import zlib

    size = path.stat().st_size
    with open(path, "rb") as fh:
        header = fh.read(128)
        if len(header) < 128 or header[126:128] not in (b"IM", b"MI"):
            return size  # v4 or not a v5 file: nothing compressed (loadmat decides what it is)
        order = "<" if header[126:128] == b"IM" else ">"
        total = 128
        while True:
            tag = fh.read(8)
            if len(tag) < 8:
                return total
            dtype, nbytes = struct.unpack(order + "II", tag)
            if dtype != 15:  # miMATRIX and friends: stored as they are
                total += 8 + nbytes
                fh.seek(nbytes + (-nbytes % 8), 1)
            else:  # miCOMPRESSED
                dec, left = zlib.decompressobj(), nbytes
                while left > 0:
                    piece = fh.read(min(left, 1 << 16))
                    if not piece:
                        break
                    left -= len(piece)
                    data = dec.decompress(piece, 1 << 20)
                    total += len(data)
                    while dec.unconsumed_tail:
                        total += len(dec.decompress(dec.unconsumed_tail, 1 << 20))
                        if stop_after is not None and total > stop_after:
                            return total
                    if stop_after is not None and total > stop_after:
                        return total
            if stop_after is not None and total > stop_after:
                return total


def _is_v73(path: Path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(128).startswith(b"MATLAB 7.3")


def _vector(a, name: str, n: int | None, where: str) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype == object:  # cell array of strings
        a = np.array([str(np.asarray(v).squeeze()) for v in a.ravel()])
    a = a.squeeze() if a.ndim > 1 and 1 in a.shape else a
    if a.ndim != 1:
        raise ValueError(f"{where}variable {name!r} must be a vector, has shape {a.shape}")
    if n is not None and len(a) != n:
        raise ValueError(f"{where}variable {name!r} has {len(a)} values, expected {n}")
    return a


def _matrix(a, name: str, n: int, k: int, where: str) -> np.ndarray:
    a = np.asarray(a, float)
    if a.shape == (k, n) and n != k:
        a = a.T
    if a.shape != (n, k):
        raise ValueError(f"{where}variable {name!r} must be ({n}, {k}), has shape {a.shape}")
    return a


def read_mat(path: str | Path, *, map: dict | None = None, fps: float | None = None, units: str = "um",
             time_units: str = "s", pixel_size_um: float | None = None, track_id: str | None = None,
             head_axis_forward: bool = False, max_bytes: int = MAX_MAT_BYTES) -> Tracks:
    """Read head tracks (and orientation) from a MATLAB file.

    Parameters
    ----------
    map : dict, optional
        ``{role: variable name}``; roles are ``track_id t frame x y z position tangent normal
        binormal quaternion`` (also ``e3``/``e1`` for tangent/normal).
    fps : float, optional
        Frames per second (needed with ``frame``).
    units, time_units : str
        Units of positions (um, nm, mm, px) and of ``t`` (s, ms, frame).
    max_bytes : int
        Refuse a file whose variables expand to more than this many bytes (default 1 GiB): a
        small compressed file can expand to gigabytes. Checked by streaming, before loading.
    """
    from scipy.io import loadmat

    path = check_regular_file(path, "MATLAB")
    where = f"{path}: "
    if _is_v73(path):
        raise ValueError(f"{where}MATLAB v7.3 (HDF5) files are not supported; in MATLAB re-save with "
                         "save(FILE, '-v7') or export the variables to CSV")
    try:
        expanded = mat_decompressed_bytes(path, stop_after=max_bytes)
    except Exception as exc:  # zlib.error, struct.error: a corrupt file
        raise ValueError(f"{where}cannot read MATLAB file ({type(exc).__name__}: {exc})") from None
    if expanded > max_bytes:
        raise ValueError(f"{where}the variables expand to more than {max_bytes} bytes (limit max_bytes; the file is "
                         f"{path.stat().st_size} bytes compressed): refused")
    try:
        mat = loadmat(path, squeeze_me=False)
    except Exception as exc:  # scipy raises many kinds on corrupt files; all mean "unreadable"
        raise ValueError(f"{where}cannot read MATLAB file ({type(exc).__name__}: {exc})") from None
    variables = {k: v for k, v in mat.items() if not k.startswith("__")}
    lower = {k.lower(): k for k in variables}
    mapping = {"e3": "tangent", "e1": "normal", "e2": "binormal"}
    roles = {mapping.get(k, k): v for k, v in (map or {}).items()}
    found: dict[str, str] = {}
    for role, names in MAT_NAMES.items():
        if role in roles:
            if roles[role] not in variables:
                raise ValueError(f"{where}mapped variable {roles[role]!r} (for {role}) not found; variables are "
                                 f"{sorted(variables)}")
            found[role] = roles[role]
        else:
            # exact names first (MATLAB is case-sensitive: T may be a tangent, t a time)
            hit = next((n for n in names if n in variables and n not in found.values()), None) or \
                next((lower[n] for n in names if n in lower and lower[n] not in found.values()
                      and lower[n] not in roles.values()), None)
            if hit is not None and hit not in found.values():
                found[role] = hit
    if "position" in found and "x" not in roles:
        pos = np.asarray(variables[found["position"]], float)
        pos = pos.T if pos.shape[0] in (2, 3) and pos.shape[1] not in (2, 3) else pos
        cols = {"x": pos[:, 0], "y": pos[:, 1]}
        if pos.shape[1] > 2:
            cols["z"] = pos[:, 2]
    else:
        if "x" not in found or "y" not in found:
            raise ValueError(f"{where}no positions: need x and y (or position) variables; variables are "
                             f"{sorted(variables)} (map them with map={{'x': NAME, ...}})")
        n0 = np.asarray(variables[found["x"]]).size
        cols = {c: _vector(variables[found[c]], found[c], n0, where).astype(float) for c in ("x", "y", "z") if c in found}
    n = len(cols["x"])
    raw = pd.DataFrame(cols)
    for role in ("t", "frame", "track_id"):
        if role in found:
            raw[role] = _vector(variables[found[role]], found[role], n, where)
    problems: list[Problem] = []
    if "track_id" not in raw.columns:
        raw["track_id"] = track_id or path.stem
        problems.append(Problem("single_track", f"no track variable: one track {raw['track_id'].iloc[0]!r}",
                                severity="info", file=str(path)))
    raw["track_id"] = [str(v).removesuffix(".0") if isinstance(v, (float, np.floating)) else str(v) for v in raw["track_id"]]
    e2 = None
    if "quaternion" in found:
        raw[QUAT_COLUMNS] = _matrix(variables[found["quaternion"]], found["quaternion"], n, 4, where)
    elif "tangent" in found:
        raw[E3_COLUMNS] = _matrix(variables[found["tangent"]], found["tangent"], n, 3, where)
        if "normal" in found:
            raw[E1_COLUMNS] = _matrix(variables[found["normal"]], found["normal"], n, 3, where)
            if "binormal" in found:
                e2 = _matrix(variables[found["binormal"]], found["binormal"], n, 3, where)
    raw["_row"] = np.arange(n)
    meta = {"provenance": {"mat_variables": found}}
    return finalize_tracks(raw, meta, problems, file=str(path), source_format="mat", length_unit=units,
                           pixel_size_um=pixel_size_um, time_unit=time_units, fps=fps,
                           head_axis_forward=head_axis_forward, e2=e2)
