"""Block bootstrap over whole beats, computed from per-block statistics.

Every estimator in :mod:`spermtrack.observables` is a smooth function of sums over
samples (bin sums of the head axes, scatter matrices of lagged differences, cross
covariances of the path with itself one screw step later). Those sums are taken once
per *block* of whole beats; a bootstrap replicate is then a weighted sum of block
statistics (weights = how often each block was drawn), so replicates cost nothing
per sample.

Why blocks of whole beats rather than whole rotations: the signal the estimators use
is exactly periodic in the beat (every block of whole beats contains every beat phase),
measurement noise is independent between frames, and a track of five rotations has
only five rotation blocks, too few for a stable 90 % interval; a block of whole beats
keeps the structure and gives tens of blocks.
"""
from __future__ import annotations

import zlib

import numpy as np
from scipy import stats


def track_rng(seed: int, track_id: str) -> np.random.Generator:
    """A generator that depends only on ``seed`` and the track id (not on batching)."""
    return np.random.default_rng([int(seed), zlib.crc32(str(track_id).encode())])


def block_weights(n_blocks: np.ndarray, n_boot: int, k_max: int, track_ids, seed: int) -> np.ndarray:
    """Bootstrap draw counts ``(B, n_boot, k_max)``: block ``k`` of track ``b`` drawn ``w`` times.

    Each replicate draws ``n_blocks[b]`` blocks with replacement from the track's own
    blocks; unused slots (``k >= n_blocks[b]``) get weight 0.
    """
    B = len(n_blocks)
    w = np.zeros((B, n_boot, k_max))
    for b in range(B):
        nb = int(n_blocks[b])
        if nb <= 0:
            continue
        idx = track_rng(seed, track_ids[b]).integers(0, nb, size=(n_boot, nb))
        # counts per (replicate, block): one bincount over flat slots (np.add.at is far slower)
        slots = (np.arange(n_boot)[:, None] * k_max + idx).ravel()
        w[b] = np.bincount(slots, minlength=n_boot * k_max).reshape(n_boot, k_max)
    return w


def _resampled_blocks(B: int, n_blocks: np.ndarray | None) -> np.ndarray:
    """``K`` per track: the resampled blocks (at least 2), infinite without blocks."""
    return np.full(B, np.inf) if n_blocks is None else np.maximum(np.asarray(n_blocks, float), 2)


def _small_sample_variance(K: np.ndarray) -> np.ndarray:
    """``K / (K - 1)`` for ``K`` resampled blocks (1 for infinitely many)."""
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(K), K / (K - 1), 1.0)


def standard_error(point: np.ndarray, reps: np.ndarray, n_blocks: np.ndarray | None = None) -> np.ndarray:
    """The standard error of :func:`summarize` alone (no percentiles: nothing is sorted).

    ``sqrt(K/(K-1))`` times the standard deviation of the finite replicates ``(B, n_boot)``;
    NaN where fewer than 10 are finite or ``point`` is not finite.
    """
    # rows contiguous whatever the caller's layout: the sums then run in the same order for a
    # track in any batch (a track's numbers do not depend on its batch mates)
    reps = np.ascontiguousarray(reps, float)
    finite = np.isfinite(reps)
    n_ok = finite.sum(axis=1)
    x = np.where(finite, reps, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        dev = np.where(finite, x - (x.sum(axis=1) / n_ok)[:, None], 0.0)
        se = np.sqrt(_small_sample_variance(_resampled_blocks(len(reps), n_blocks)) * (dev * dev).sum(axis=1)
                     / (n_ok - 1))
    return np.where((n_ok < 10) | ~np.isfinite(point), np.nan, se)


def summarize(point: np.ndarray, reps: np.ndarray, ci: float, n_blocks: np.ndarray | None = None):
    """Standard error and interval from bootstrap replicates ``(B, n_boot)``.

    Returns ``(se, lo, hi)``. Small-sample corrections for ``n_blocks`` resampled blocks
    (the bootstrap variance of a mean of K blocks is low by (K-1)/K, and a K-block
    estimate of the spread calls for Student's t with K-1 degrees of freedom):
    ``se = sqrt(K/(K-1)) * sd(replicates)`` (:func:`standard_error`) and the interval is the
    percentile interval of the replicates, re-centred on the point estimate (offsets from the
    replicate median) and widened by ``sqrt(K/(K-1)) * t_{K-1} / z``. NaN where fewer than 10
    replicates are finite or the point estimate is not finite; infinite replicates (a
    period with no rotation) count in the percentiles but not in the standard error.
    """
    reps = np.ascontiguousarray(reps, float)
    B = len(reps)
    q = (1 - ci) / 2
    K = _resampled_blocks(B, n_blocks)
    t_f = np.where(np.isfinite(K), stats.t.ppf(1 - q, np.where(np.isfinite(K), K - 1, 1)), stats.norm.ppf(1 - q))
    widen = np.sqrt(_small_sample_variance(K)) * t_f / stats.norm.ppf(1 - q)
    se = standard_error(point, reps, n_blocks)
    med, low, high = _percentiles(reps, (0.5, q, 1 - q))
    with np.errstate(invalid="ignore"):
        lo = point + widen * (low - med)
        hi = point + widen * (high - med)
    bad = np.isnan(se)
    lo[bad] = np.nan
    hi[bad] = np.nan
    return se, lo, hi


def _percentiles(reps: np.ndarray, qs) -> list[np.ndarray]:
    """Row-wise linear-interpolation quantiles ``qs`` ignoring NaN (vectorised ``np.nanquantile``), one sort."""
    srt = np.sort(reps, axis=1)  # NaN last
    n = (~np.isnan(reps)).sum(axis=1)
    rows = np.arange(len(reps))
    out = []
    for q in qs:
        pos = q * np.maximum(n - 1, 0)
        lo = np.floor(pos).astype(int)
        hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
        a, b = srt[rows, lo], srt[rows, hi]
        with np.errstate(invalid="ignore"):
            value = np.where(b == a, a, a + (pos - lo) * (b - a))
        out.append(np.where(n > 0, value, np.nan))
    return out


def contract(weights: np.ndarray, block_stats: np.ndarray) -> np.ndarray:
    """Replicate sums: ``weights`` (B, R, K) times ``block_stats`` (B, K, ...) -> (B, R, ...) (BLAS)."""
    B, K = block_stats.shape[:2]
    tail = block_stats.shape[2:]
    return np.matmul(weights, block_stats.reshape(B, K, -1)).reshape((B, weights.shape[1]) + tail)
