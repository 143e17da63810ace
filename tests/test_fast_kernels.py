"""The fast numerical kernels of the observables, path modes and CASA against their plain definitions.

Issue 16 (analysis at scale): block sums as one matrix product per block, the turn of the
co-rotating frame by angle addition over blocks of samples, Fourier harmonics by angle
addition, the scatter matrix as one product per track, bootstrap standard errors without
sorting, column sums by ``einsum`` and CASA stacks sized by samples. Each is checked against
the direct formula it replaces; the layout-dependent ones also for bit-identical results
whatever the batch (a track's numbers never depend on the tracks computed with it).
"""
import numpy as np
import pandas as pd
import pytest

from spermtrack.classify import _geometry as geo
from spermtrack.observables import phase, precession
from spermtrack.observables.bootstrap import standard_error, summarize
from spermtrack.observables.sampling import block_products, block_sums


def _edges():
    # uneven blocks, an empty block and an unused tail (samples past the last edge)
    return np.array([[0, 7, 7, 20, 31], [3, 10, 25, 26, 26]])


def test_block_products_and_sums_equal_sums_over_each_block():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 40, 3)), rng.normal(size=(2, 40, 4))
    edges = _edges()
    got = block_products(a, b, edges)
    assert got.shape == (2, 4, 3, 4)
    sums = block_sums(b[..., None] * np.ones(2), edges)
    for t in range(2):
        for k in range(4):
            s0, s1 = edges[t, k], edges[t, k + 1]
            np.testing.assert_allclose(got[t, k], a[t, s0:s1].T @ b[t, s0:s1], rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(sums[t, k], b[t, s0:s1, :, None].sum(axis=0) * np.ones(2), rtol=1e-13, atol=1e-13)
    assert (got[0, 1] == 0).all() and (got[1, 3] == 0).all()  # empty blocks
    # a track's block sums do not depend on the other tracks of the batch
    assert (block_products(a[1:], b[1:], edges[1:]) == got[1:]).all()


def test_block_products_of_a_track_are_the_same_alone_and_beside_longer_blocks():
    """Uniform blocks are a view of the samples; beside a track with longer blocks they are
    gathered and zero-padded. The sums are the same bits either way."""
    rng = np.random.default_rng(6)
    a, b = rng.normal(size=(2, 2000, 10)), rng.normal(size=(2, 2000, 9))
    uniform, longer = np.arange(0, 201, 50), np.array([0, 80, 160, 240, 321])
    alone = block_products(a[:1], b[:1], uniform[None])
    beside = block_products(a, b, np.stack([uniform, longer]))
    assert (beside[0] == alone[0]).all()
    np.testing.assert_allclose(beside[1, 3], a[1, 240:321].T @ b[1, 240:321], rtol=1e-13)


@pytest.mark.parametrize("n", [1, 63, 64, 65, 2000])
def test_cos_sin_ramp_equals_the_trigonometric_functions(n):
    rate = np.array([[0.0, 1e-3, -0.4], [0.9, 2.5, -3.1]])
    c, s = phase.cos_sin_ramp(rate, n)
    angle = rate[..., None] * np.arange(n)
    assert c.shape == s.shape == (2, 3, n)
    # to the round-off of the angle itself (|angle| up to 6,200 rad: 1e-12)
    np.testing.assert_allclose(c, np.cos(angle), rtol=0, atol=2e-12)
    np.testing.assert_allclose(s, np.sin(angle), rtol=0, atol=2e-12)
    assert (c[:, :, 0] == 1).all() and (s[:, :, 0] == 0).all()


def test_fourier_harmonics_by_angle_addition_equal_the_direct_formula():
    phi = np.arange(3000) / 7.3
    H = 6
    got = phase._fourier(phi, H, nyquist=True)
    direct = [np.ones_like(phi)]
    for h in range(1, H + 1):
        direct += [np.cos(2 * np.pi * h * phi), np.sin(2 * np.pi * h * phi)]
    direct.append(np.cos(2 * np.pi * (H + 1) * phi))
    np.testing.assert_allclose(got, np.stack(direct, axis=-1), rtol=0, atol=5e-12)


def test_basis_shared_by_tracks_with_the_same_sampling_equals_each_alone():
    spb = np.array([10.0, 7.3, 10.0, 7.3])
    J = np.array([1990, 1993, 1990, 1993])
    together = phase.basis(2000, spb, J)
    for b in range(4):
        alone = phase.basis(2000, spb[b:b + 1], J[b:b + 1])
        P = alone.X.shape[-1]
        assert (together.X[b, :, :P] == alone.X[0]).all() and (together.X[b, :, P:] == 0).all()
        assert (together.E[b, :, :P] == alone.E[0]).all()
        assert together.n_terms[b] == alone.n_terms[0] and together.nodes[b] == alone.nodes[0]


def test_scatter_is_the_sum_of_the_per_sample_outer_products():
    d = np.random.default_rng(1).normal(size=(3, 50, 2, 3))
    direct = np.einsum("bnai,bnaj->bij", d, d)
    np.testing.assert_allclose(precession.scatter(d), direct, rtol=1e-13)
    assert (precession.scatter(d[1:2]) == precession.scatter(d)[1:2]).all()


def test_standard_error_is_the_small_sample_corrected_spread_of_finite_replicates():
    rng = np.random.default_rng(2)
    reps = rng.normal(5.0, 0.3, size=(4, 200))
    reps[1, :5] = np.inf  # a replicate without rotation: counted in percentiles, not in the spread
    reps[2, :195] = np.nan  # fewer than 10 finite replicates: no error
    point = np.array([5.0, 5.0, 5.0, np.nan])  # no point estimate: no error
    K = np.array([12, 40, 40, 40])
    se = standard_error(point, reps, K)
    expect = np.sqrt(K[0] / (K[0] - 1)) * np.std(reps[0], ddof=1)
    assert se[0] == pytest.approx(expect, rel=1e-13)
    assert se[1] == pytest.approx(np.sqrt(40 / 39) * np.std(reps[1, 5:], ddof=1), rel=1e-13)
    assert np.isnan(se[2]) and np.isnan(se[3])
    assert (summarize(point, reps, 0.9, K)[0][:2] == se[:2]).all()
    # a non-contiguous view of replicates gives the same bits as a contiguous copy (batch layout)
    wide = np.repeat(reps[:, :, None], 3, axis=2)[:, :, 1]
    assert not wide.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(standard_error(point, wide, K), se)


def test_summarize_percentile_interval_equals_nanquantile():
    rng = np.random.default_rng(3)
    reps = rng.normal(0, 1, size=(3, 200))
    reps[0, :30] = np.nan
    se, lo, hi = summarize(np.zeros(3), reps, 0.9)  # no blocks: widened by 1
    med = np.nanquantile(reps, 0.5, axis=1)
    np.testing.assert_allclose(lo, np.nanquantile(reps, 0.05, axis=1) - med, rtol=1e-13)
    np.testing.assert_allclose(hi, np.nanquantile(reps, 0.95, axis=1) - med, rtol=1e-13)


def test_column_sums_and_covariance_equal_numpy():
    x = np.random.default_rng(4).normal(3.0, 2.0, size=(4800, 3))
    np.testing.assert_allclose(geo.column_sums(x), x.sum(axis=0), rtol=1e-13)
    np.testing.assert_allclose(geo.covariance(x), np.cov(x.T), rtol=1e-12)


def test_casa_stacks_do_not_change_any_track(monkeypatch):
    """CASA of tracks stacked by thousands equals each track in a stack of its own, bit for bit."""
    from test_observables_bench import make_population

    from spermtrack.casa import batch, casa

    tracks = make_population(12, n_frames=300, seed=5)
    stacked = casa(tracks)
    monkeypatch.setattr(batch, "STACK_SAMPLES", 1)
    assert batch.stack_size(300) == 1
    alone = casa(tracks)
    pd.testing.assert_frame_equal(stacked, alone, check_exact=True)


def test_continuity_flips_equal_a_running_sign_per_track():
    """Sign continuity from boolean running parities equals the sample-by-sample rule."""
    from spermtrack.orientation import continuity_flips, continuity_signs

    rng = np.random.default_rng(7)
    q = rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    groups = np.repeat([3, 1, 2], [120, 1, 179])  # one single-sample track
    expect = np.ones(len(q))
    for i in range(1, len(q)):  # keep each track's first sign; flip whenever the next sample points away
        if groups[i] == groups[i - 1]:
            expect[i] = expect[i - 1] * (1.0 if q[i] @ q[i - 1] >= 0 else -1.0)
    np.testing.assert_array_equal(continuity_flips(q, groups), expect < 0)
    np.testing.assert_array_equal(continuity_signs(q, groups), expect)
    assert ((continuity_signs(q)[:, None] * q)[1:] * (continuity_signs(q)[:, None] * q)[:-1]).sum(1).min() >= 0
    assert continuity_flips(q[:1]).tolist() == [False]


def test_track_row_starts_are_the_runs_of_equal_ids():
    """From factorize codes: the runs the direct comparison of the ids as objects finds, for text
    ids of a pandas string column, object ids, and a table with no rows."""
    import pandas as pd

    from spermtrack.tracks import track_row_starts

    ids = ["c2", "c2", "c10", "c10", "c10", "a", "c2", "x y", "x y"]  # c2 again after others: a new run
    for col in (pd.Series(ids, dtype="str"), pd.Series(ids, dtype=object)):
        starts, names = track_row_starts(col)
        tid = col.to_numpy()
        direct = np.flatnonzero(np.r_[True, tid[1:] != tid[:-1]])
        np.testing.assert_array_equal(starts, direct)
        assert names == [str(tid[s]) for s in direct] == ["c2", "c10", "a", "c2", "x y"]
    starts, names = track_row_starts(pd.Series([], dtype="str"))
    assert len(starts) == 0 and names == []
