"""Sampling helpers shared by the estimators: beat-phase bins, whole-beat windows, bootstrap
blocks, grouped and block sums, lagged copies.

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
    K = np.floor((n_samples - 1) / spb + 1e-6).astype(int)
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
    phase = np.mod(j / spb[:, None] + 1e-6, 1.0)
    return np.minimum((phase * n_bins[:, None]).astype(int), n_bins[:, None] - 1), n_bins


def block_layout(K, max_blocks: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Whole beats per bootstrap block and number of blocks for tracks of ``K`` whole beats.

    Blocks are runs of ``ceil(K / max_blocks)`` beats; ``n_blocks - 1`` is the number of degrees
    of freedom of a bootstrap standard error (used by :func:`spermtrack.lut.infer` for the
    reference distribution of its test). ``max_blocks`` is the default of
    :func:`spermtrack.observables.estimate`.
    """
    K = np.asarray(K)
    beats_per_block = np.maximum(1, np.ceil(K / max_blocks)).astype(int)
    return beats_per_block, np.ceil(K / beats_per_block).astype(int)


def beat_blocks(n_samples: int, spb: np.ndarray, K: np.ndarray, max_blocks: int):
    """Bootstrap blocks: runs of ``ceil(K / max_blocks)`` whole beats covering the whole-beat window.

    Returns
    -------
    blk : (B, N) block of every sample (-1 outside the whole-beat window).
    n_blocks : (B,) number of blocks.
    edges : (B, max(n_blocks) + 1) first sample of every block (and the end of the last);
        blocks beyond ``n_blocks`` are empty.
    """
    beats_per_block, n_blocks = block_layout(K, max_blocks)
    _, J = whole_beat_window(n_samples, spb)
    j = np.arange(n_samples)[None, :]
    blk = np.floor(j / (spb[:, None] * beats_per_block[:, None]) + 1e-6).astype(int)
    blk = np.where((blk < n_blocks[:, None]) & (j < J[:, None]), blk, -1)
    k = np.arange(int(n_blocks.max()) + 1)[None, :]
    edges = np.ceil(k * spb[:, None] * beats_per_block[:, None] - 1e-6).astype(int)
    edges = np.minimum(edges, J[:, None])
    return blk, n_blocks, edges


def block_index(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices of every block ``(B, KB, L)`` (``L`` the longest block) and which are in it.

    Block ``k`` of track ``b`` is samples ``edges[b, k] .. edges[b, k + 1] - 1``; the padding
    (index 0) is marked False.
    """
    lengths = np.diff(edges, axis=1)
    L = max(int(lengths.max(initial=0)), 1)
    inside = np.arange(L) < lengths[..., None]
    return np.where(inside, edges[:, :-1, None] + np.arange(L), 0), inside


def sample_blocks(a: np.ndarray, edges: np.ndarray, zero_padding: bool = True) -> np.ndarray:
    """The samples of every block, ``(B, N, C)`` -> ``(B, KB, L, C)`` (``L`` the longest block).

    Padding rows are zero (or, with ``zero_padding=False``, arbitrary samples: for the second
    factor of a product whose first is zero-padded). When every block of every track has the
    same length and start, the blocks are a view of ``a`` (no copy).
    """
    B, C = a.shape[0], a.shape[-1]
    KB = edges.shape[1] - 1
    lengths = np.diff(edges, axis=1)
    if KB and (lengths == lengths[0, 0]).all() and (edges[:, 0] == edges[0, 0]).all():
        s0, L = int(edges[0, 0]), int(lengths[0, 0])
        if L:
            return a[:, s0:s0 + KB * L].reshape(B, KB, L, C)
    idx, inside = block_index(edges)
    N = a.shape[1]
    # rows of the flattened samples: np.take along the first axis copies whole rows (5 x faster
    # than fancy indexing of the 3-D array)
    blocks = np.take(a.reshape(B * N, C), np.arange(B)[:, None, None] * N + idx, axis=0)
    return blocks * inside[..., None] if zero_padding else blocks


def block_products(a: np.ndarray, b: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """``sum_n a_n b_n^T`` over each block of samples: (B, N, Ca), (B, N, Cb) -> (B, KB, Ca, Cb).

    One matrix product per block over its samples (:func:`sample_blocks`), instead of
    per-sample outer products and running sums: 2-7 times faster, and no round-off from
    differences of running sums. The zero padding of shorter blocks adds exact zeros, so a
    track's sums do not depend on the blocks of the other tracks in the batch.
    """
    return np.matmul(np.swapaxes(sample_blocks(a, edges), -1, -2), sample_blocks(b, edges, zero_padding=False))


def block_sums(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Sums of ``values`` (B, N, ...) over contiguous sample ranges ``[edges[k], edges[k+1])`` -> (B, K, ...)."""
    B, N = values.shape[:2]
    sums = block_products(np.ones((B, N, 1)), values.reshape(B, N, -1), edges)[:, :, 0]
    return sums.reshape(sums.shape[:2] + values.shape[2:])


def shifted(x: np.ndarray, lag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x[b, j + lag[b]]`` for every track (B, N, ...), zero past the end, and the validity mask (B, N)."""
    B, N = x.shape[:2]
    out = np.zeros_like(x)
    valid = np.zeros((B, N), bool)
    for b in range(B):
        L = int(lag[b])
        if 0 <= L < N:
            out[b, : N - L] = x[b, L:]
            valid[b, : N - L] = True
    return out, valid


def grouped_sum(values: np.ndarray, groups: np.ndarray, n_groups: int) -> np.ndarray:
    """Sum ``values`` ``(B, N, *shape)`` into groups ``(B, N)`` (ints, -1 = skip) -> ``(B, n_groups, *shape)``."""
    B, N = groups.shape
    shape = values.shape[2:]
    cols = np.ascontiguousarray(values.reshape(B * N, -1).T)  # (C, B*N): contiguous rows for bincount
    g = groups.reshape(-1)
    dump = B * n_groups  # samples with group -1 land in one extra slot, dropped below
    idx = np.where(g >= 0, np.repeat(np.arange(B) * n_groups, N) + g, dump)
    out = np.empty((B * n_groups, cols.shape[0]))
    for c in range(cols.shape[0]):
        out[:, c] = np.bincount(idx, weights=cols[c], minlength=dump + 1)[:dump]
    return out.reshape((B, n_groups) + shape)
