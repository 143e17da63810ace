"""Orientation columns <-> :class:`scipy.spatial.transform.Rotation`.

Convention: the rotation maps body to lab; its matrix columns are the
directors ``[xi1 xi2 xi3]`` in lab coordinates; ``xi3`` points from the head towards
the flagellum; ``xi2 = xi3 x xi1``. Quaternions are scalar first ``(qw, qx, qy, qz)``.
Every conversion goes through ``Rotation``; nothing here hand-rolls quaternion algebra.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

QUAT_COLUMNS = ["qw", "qx", "qy", "qz"]
E3_COLUMNS = ["e3x", "e3y", "e3z"]
E1_COLUMNS = ["e1x", "e1y", "e1z"]

OrientationKind = Literal["quaternion", "directors", "e3", None]


def orientation_kind(df: pd.DataFrame) -> OrientationKind:
    """Which orientation information a track table carries.

    Returns ``"quaternion"`` (full, from qw..qz), ``"directors"`` (full, from e3 and e1),
    ``"e3"`` (head long axis only) or ``None``. Columns that are present but entirely
    NaN count as absent.
    """

    def has(cols):
        return all(c in df.columns for c in cols) and bool(df[cols].notna().all(axis=1).any())

    if has(QUAT_COLUMNS):
        return "quaternion"
    if has(E3_COLUMNS) and has(E1_COLUMNS):
        return "directors"
    if has(E3_COLUMNS):
        return "e3"
    return None


def rotations_from_quaternions(q: np.ndarray) -> Rotation:
    """``(n, 4)`` scalar-first quaternions -> ``Rotation`` (normalised by scipy)."""
    return Rotation.from_quat(np.asarray(q, dtype=float), scalar_first=True)


def rotations_from_directors(e3: np.ndarray, e1: np.ndarray) -> Rotation:
    """Directors xi3 and xi1 ``(n, 3)`` -> ``Rotation`` with columns ``[xi1, xi3 x xi1, xi3]``.

    The inputs must be close to orthonormal (see :func:`spermtrack.io` for repair); the
    matrix is passed to ``Rotation.from_matrix``, which projects onto SO(3).
    """
    e3 = np.asarray(e3, float)
    e1 = np.asarray(e1, float)
    e2 = np.cross(e3, e1)
    mat = np.stack([e1, e2, e3], axis=-1)
    return Rotation.from_matrix(mat)


def track_rotations(df: pd.DataFrame) -> Rotation | None:
    """Full orientation of every row of one track as a ``Rotation`` (None if not available)."""
    kind = orientation_kind(df)
    if kind == "quaternion":
        return rotations_from_quaternions(df[QUAT_COLUMNS].to_numpy(float))
    if kind == "directors":
        return rotations_from_directors(df[E3_COLUMNS].to_numpy(float), df[E1_COLUMNS].to_numpy(float))
    return None


def track_axes(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """Body axes of one track in lab coordinates.

    Returns a dict with ``"e1"``, ``"e2"``, ``"e3"`` arrays ``(n, 3)`` when the full
    orientation is known, ``{"e3": ...}`` when only the head axis is known, else ``{}``.
    """
    rot = track_rotations(df)
    if rot is not None:
        m = rot.as_matrix()
        return {"e1": m[:, :, 0], "e2": m[:, :, 1], "e3": m[:, :, 2]}
    if orientation_kind(df) == "e3":
        e3 = df[E3_COLUMNS].to_numpy(float)
        return {"e3": e3 / np.linalg.norm(e3, axis=1, keepdims=True)}
    return {}


def continuous_quaternions(rot: Rotation, groups: np.ndarray | None = None) -> np.ndarray:
    """Scalar-first quaternions of ``rot`` with the sign chosen continuous along the sequence.

    ``q`` and ``-q`` are the same rotation; consecutive samples are made to have a
    non-negative dot product so the columns are smooth in time. The first sample keeps its
    sign. With ``groups`` (one label per sample, each group's samples contiguous, e.g. the
    track ids of a sorted table) every group is made continuous on its own, in one pass.
    """
    q = rot.as_quat(scalar_first=True)
    return q * continuity_signs(q, groups)[:, None]


def continuity_signs(q: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
    """``+1``/``-1`` per sample that makes the quaternions ``q`` sign-continuous (see :func:`continuous_quaternions`).

    ``q`` is ``(n, 4)`` (either component order: only dot products of consecutive rows are
    used). The first sample of each group keeps its sign; ``groups`` are labels (any type, each
    group's samples contiguous), e.g. integer codes of the track ids of a sorted table.
    """
    return np.where(continuity_flips(q, groups), -1.0, 1.0)


def continuity_flips(q: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
    """The samples whose sign :func:`continuity_signs` flips (bool ``(n,)``).

    A sample is flipped when an odd number of sign changes (negative dot products of
    consecutive quaternions) lies between it and the first sample of its group. Boolean work
    arrays throughout: on 10⁷ rows the integer running counts cost more in fresh memory than
    in arithmetic.
    """
    n = len(q)
    if n < 2:
        return np.zeros(n, bool)
    step_flip = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0  # between samples i and i + 1
    starts = np.zeros(1, np.intp)
    if groups is not None:
        groups = np.asarray(groups)
        new_group = groups[1:] != groups[:-1]
        step_flip &= ~new_group
        starts = np.concatenate([starts, 1 + np.flatnonzero(new_group)])
    parity = np.empty(n, bool)  # odd number of sign changes since the first sample
    parity[0] = False
    np.logical_xor.accumulate(step_flip, out=parity[1:])
    return parity ^ np.repeat(parity[starts], np.diff(np.append(starts, n)))


def rotation_columns(rot: Rotation) -> pd.DataFrame:
    """``Rotation`` -> DataFrame with columns qw, qx, qy, qz (sign-continuous)."""
    return pd.DataFrame(continuous_quaternions(rot), columns=QUAT_COLUMNS)
