"""Sampling helpers shared by the estimators: beat phase bins, whole-beat windows, blocks,
and the moving average over one beat (the "average path").

All functions work on batches of equal-length tracks: arrays ``(B, N, ...)`` with a
per-track number of samples per beat ``spb`` (``(B,)``, float).
"""
from __future__ import annotations

import numpy as np


def whole_beat_window(n_samples: int, spb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Number of whole beats ``K`` in a track and the number of samples ``J`` covering them.

    The window is samples ``0 .. J-1`` with ``J = round(K * spb)``: for an integer number
    of samples per beat it holds every beat phase exactly ``K`` times.
    """
    K = np.floor((n_samples - 1) / spb + 1e-9).astype(int)
    J = np.minimum(np.rint(K * spb).astype(int), n_samples)
    return K, J


def phase_bins(n_samples: int, spb: np.ndarray, max_bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Beat-phase bin of every sample ``(B, N)`` and the number of bins per track ``(B,)``.

    The phase is counted from the first sample (a time shift only relabels the bins).
    With an integer number of samples per beat up to ``max_bins`` every bin holds one
    exact sample phase.
    """
    n_bins = np.clip(np.rint(spb), 1, max_bins).astype(int)
    j = np.arange(n_samples)[None, :]
    phase = np.mod(j / spb[:, None] + 1e-9, 1.0)
    return np.minimum((phase * n_bins[:, None]).astype(int), n_bins[:, None] - 1), n_bins


def beat_blocks(n_samples: int, spb: np.ndarray, K: np.ndarray, max_blocks: int) -> tuple[np.ndarray, np.ndarray]:
    """Bootstrap block of every sample ``(B, N)`` (-1 outside the whole-beat window) and block counts.

    Blocks are runs of ``ceil(K / max_blocks)`` whole beats.
    """
    beats_per_block = np.maximum(1, np.ceil(K / max_blocks)).astype(int)
    n_blocks = np.ceil(K / beats_per_block).astype(int)
    j = np.arange(n_samples)[None, :]
    blk = np.floor(j / (spb[:, None] * beats_per_block[:, None]) + 1e-9).astype(int)
    blk = np.where(blk < n_blocks[:, None], blk, -1)
    return blk, n_blocks


def grouped_sum(values: np.ndarray, groups: np.ndarray, n_groups: int) -> np.ndarray:
    """Sum ``values`` ``(B, N, *shape)`` into groups ``(B, N)`` (ints, -1 = skip) -> ``(B, n_groups, *shape)``."""
    B, N = groups.shape
    shape = values.shape[2:]
    flat = values.reshape(B * N, -1)
    g = groups.reshape(-1)
    keep = g >= 0
    idx = (np.repeat(np.arange(B), N) * n_groups + g)[keep]
    out = np.empty((B * n_groups, flat.shape[1]))
    for c in range(flat.shape[1]):
        out[:, c] = np.bincount(idx, weights=flat[keep, c], minlength=B * n_groups)
    return out.reshape((B, n_groups) + shape)


def moving_average_one_beat(x: np.ndarray, spb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Average path: mean of the linearly interpolated path over one beat centred on each sample.

    Parameters
    ----------
    x : (B, N, 3) positions.
    spb : (B,) samples per beat (any positive real; the window ends fall between samples
        and are handled exactly for the piecewise-linear interpolant).

    Returns
    -------
    xbar : (B, N, 3) averaged path (NaN within half a beat of either end).
    valid : (B, N) bool.
    """
    B, N, _ = x.shape
    # cumulative integral of the piecewise-linear interpolant, in sample units
    seg = 0.5 * (x[:, 1:] + x[:, :-1])
    I = np.concatenate([np.zeros((B, 1, 3)), np.cumsum(seg, axis=1)], axis=1)
    h = 0.5 * spb[:, None]
    j = np.arange(N)[None, :].astype(float)

    def integral_at(s):
        s = np.clip(s, 0, N - 1)
        k = np.minimum(np.floor(s).astype(int), N - 2)
        f = (s - k)[..., None]
        bi = np.arange(B)[:, None]
        xk, xk1 = x[bi, k], x[bi, k + 1]
        return I[bi, k] + f * xk + 0.5 * f**2 * (xk1 - xk)

    xbar = (integral_at(j + h) - integral_at(j - h)) / (2 * h[..., None])
    valid = (j - h >= -1e-9) & (j + h <= N - 1 + 1e-9)
    xbar[~valid] = np.nan
    return xbar, valid
