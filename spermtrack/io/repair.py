"""Orientation checks and repairs shared by every importer (all via ``Rotation``).

* quaternions: normalised; a warning when the norm is off by more than the schema's
  ``quaternion_norm_warn``, unusable (set to NaN, error) beyond ``quaternion_norm_error``;
  the sign is made continuous along each track (q and -q are the same rotation).
* directors ``e1``/``e3`` (and ``e2`` where a source gives it): checked for unit norm,
  orthogonality and right-handedness; repaired to the nearest rotation (polar
  decomposition) when the deviation is at most ``director_orthonormal_repair``, else unusable.
* e3 only: normalised, same tolerances as quaternions.
* ``flip_head_axis``: for sources whose head axis points forward (towards the head tip):
  the rotation is composed with a half turn about xi1, so xi3 and xi2 change sign and xi1 (the
  beat plane) is kept.

Tolerances live in ``data_schema/tracks.schema.json`` (``tolerances``).
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from ..orientation import E1_COLUMNS, E3_COLUMNS, QUAT_COLUMNS, continuity_flips
from ..problems import Problem
from ..schema import tolerances


def _has(df: pd.DataFrame, cols: list[str]) -> bool:
    return all(c in df.columns for c in cols)


def _report(problems, df, mask, kind, message, severity, file, column):
    """One Problem per track for the rows in ``mask``."""
    from .finalize import report_rows

    report_rows(problems, df, mask, kind, message, severity=severity, file=file, column=column)


def polar_rotation(mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest rotation matrices (orthogonal polar factor, via batched SVD) and their determinants.

    ``mat`` is ``(n, 3, 3)``; returns ``(R, det)`` where ``det`` is the sign of ``det(mat)``
    (negative: the input frame was left-handed and cannot be repaired).
    """
    u, _, vt = np.linalg.svd(mat)
    return u @ vt, np.sign(np.linalg.det(mat))


def repair_quaternions(df: pd.DataFrame, problems: list[Problem], file: str | None = None,
                       track_codes: np.ndarray | None = None) -> pd.DataFrame:
    """Normalise quaternions, make their sign continuous per track, report what was changed.

    ``track_codes``: one integer per row naming its track (faster than comparing the id texts);
    default the ``track_id`` column. The input frame is not modified; a clean table comes back
    as it is (no copy).
    """
    if not _has(df, QUAT_COLUMNS):
        return df
    tol = tolerances()
    q = df[QUAT_COLUMNS].to_numpy(float, copy=True)
    ok = np.isfinite(q).all(axis=1)
    with np.errstate(invalid="ignore", over="ignore"):  # rows with NaN or inf are not ok: their norm is not used
        dev = np.abs(np.sqrt(np.einsum("ij,ij->i", q, q)) - 1.0)
    dev[~ok] = 0.0
    bad = ok & (dev > tol["quaternion_norm_error"])
    warn = ok & ~bad & (dev > tol["quaternion_norm_warn"])
    _report(problems, df, warn, "quaternion_norm", f"quaternion norm differs from 1 by more than "
            f"{tol['quaternion_norm_warn']} (normalised)", "warning", file, "qw")
    _report(problems, df, bad, "quaternion_norm", f"quaternion norm differs from 1 by more than "
            f"{tol['quaternion_norm_error']}: orientation unusable (set to NaN)", "error", file, "qw")
    use = ok & ~bad
    out = q  # (a copy of the table's columns)
    out[~use] = np.nan
    # normalise only where needed, so clean canonical files round-trip bit for bit
    fix = use & (dev > 1e-12)
    if fix.any():
        out[fix] = Rotation.from_quat(q[fix], scalar_first=True).as_quat(scalar_first=True, canonical=False)
    groups = np.asarray(df["track_id"] if track_codes is None else track_codes)
    # rows are sorted by track and time here: each track's rows are contiguous
    if use.all():  # (no gathered copy of every row)
        flips = continuity_flips(out, groups=groups)
    else:
        flips = np.zeros(len(q), bool)
        idx = np.flatnonzero(use)
        if len(idx) > 1:
            flips[idx] = continuity_flips(out[idx], groups=groups[idx])
    out[flips] = -out[flips]
    _report(problems, df, flips, "quaternion_sign", "quaternion sign flipped to make it continuous in time "
            "(same rotation)", "info", file, "qw")
    if fix.any() or flips.any() or not use.all():
        df = df.copy(deep=False)  # copy-on-write: the caller's frame is left as it was
        df[QUAT_COLUMNS] = out
    return df


def _unit_rows(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def repair_directors(df: pd.DataFrame, problems: list[Problem], file: str | None = None,
                     e2: np.ndarray | None = None) -> pd.DataFrame:
    """Check ``e3``/``e1`` (and an optional ``e2`` from the source), repair when close.

    Deviation = largest of ``|1 - |e_i||`` and ``|e_i . e_j|``; right-handedness requires
    ``e2 . (e3 x e1) > 0`` when ``e2`` is given. Rows within 1e-6 are kept as they are.
    """
    tol = tolerances()
    if not _has(df, E3_COLUMNS):
        return df
    df = df.copy(deep=False)  # copy-on-write: the caller's frame is left as it was
    e3 = df[E3_COLUMNS].to_numpy(float, copy=True)
    if not _has(df, E1_COLUMNS):
        ok = np.isfinite(e3).all(axis=1)
        dev = np.abs(np.linalg.norm(np.where(ok[:, None], e3, 0.0), axis=1) - 1.0)
        bad = ok & (dev > tol["quaternion_norm_error"])
        warn = ok & ~bad & (dev > tol["quaternion_norm_warn"])
        _report(problems, df, warn, "director_norm", "e3 is not unit length (normalised)", "warning", file, "e3x")
        _report(problems, df, bad, "director_norm", "e3 is far from unit length: orientation unusable (set to NaN)",
                "error", file, "e3x")
        e3 = _unit_rows(e3)
        e3[bad] = np.nan
        df[E3_COLUMNS] = e3
        return df
    e1 = df[E1_COLUMNS].to_numpy(float, copy=True)
    ok = np.isfinite(e3).all(axis=1) & np.isfinite(e1).all(axis=1)
    vecs = [e1, e3] + ([np.asarray(e2, float)] if e2 is not None else [])
    if e2 is not None:
        ok &= np.isfinite(vecs[2]).all(axis=1)
    z = lambda v: np.where(ok[:, None], v, 0.0)  # noqa: E731
    dev = np.max([np.abs(np.linalg.norm(z(v), axis=1) - 1) for v in vecs]
                 + [np.abs(np.einsum("ij,ij->i", z(a), z(b))) for i, a in enumerate(vecs) for b in vecs[i + 1:]], axis=0)
    e2m = z(vecs[2]) if e2 is not None else np.cross(z(e3), z(e1))
    mat = np.stack([z(e1), e2m, z(e3)], axis=-1)
    left = ok & (np.linalg.det(mat) <= 0)
    _report(problems, df, left, "left_handed", "directors (e1, e2, e3) form a left-handed frame: orientation "
            "unusable (set to NaN); check the axis convention", "error", file, "e1x")
    bad = ok & ~left & (dev > tol["director_orthonormal_repair"])
    fix = ok & ~left & ~bad & (dev > 1e-6)
    _report(problems, df, fix, "director_orthonormality", f"directors not orthonormal (deviation <= "
            f"{tol['director_orthonormal_repair']}): repaired to the nearest rotation (polar decomposition)",
            "warning", file, "e1x")
    _report(problems, df, bad, "director_orthonormality", f"directors far from orthonormal (deviation > "
            f"{tol['director_orthonormal_repair']}): orientation unusable (set to NaN)", "error", file, "e1x")
    if fix.any():
        rot, _ = polar_rotation(mat[fix])
        m = Rotation.from_matrix(rot).as_matrix()
        e1[fix], e3[fix] = m[:, :, 0], m[:, :, 2]
    unusable = ~ok | left | bad
    e1[unusable] = np.nan
    e3[unusable] = np.nan
    df[E1_COLUMNS], df[E3_COLUMNS] = e1, e3
    return df


def flip_head_axis(df: pd.DataFrame) -> pd.DataFrame:
    """Turn a head-axis-forward orientation into the spermtrack convention (xi3 towards the flagellum).

    Full orientations are composed with a half turn about xi1 (xi1 kept, xi2 and xi3 reversed);
    e3-only columns are negated.
    """
    df = df.copy(deep=False)
    half_turn = Rotation.from_rotvec([np.pi, 0.0, 0.0])
    if _has(df, QUAT_COLUMNS):
        q = df[QUAT_COLUMNS].to_numpy(float, copy=True)
        ok = np.isfinite(q).all(axis=1)
        if ok.any():
            q[ok] = (Rotation.from_quat(q[ok], scalar_first=True) * half_turn).as_quat(scalar_first=True)
        df[QUAT_COLUMNS] = q
    if _has(df, E3_COLUMNS):
        df[E3_COLUMNS] = -df[E3_COLUMNS].to_numpy(float, copy=True)
    return df
