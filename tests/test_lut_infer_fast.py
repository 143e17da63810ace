"""The inference's fast paths give the numbers of the plain formulas (spermtrack.lut.infer).

* the simulated null p-value takes only the two minima of each draw's deviance surface
  (:func:`_deviance_minima`): equal, bit for bit, to the minima of the full surfaces;
* one observation vector is whitened directly (``|(p - y) W|^2``), many are expanded: the two
  agree to round-off;
* the profiles evaluate every observable's spline in one vector-valued B-spline: the values of
  each spline's own evaluation to round-off.
"""
import importlib

import numpy as np
import pytest
from scipy.interpolate import RectBivariateSpline

I = importlib.import_module("spermtrack.lut.infer")  # the module (the package exports the function)

NAMES = ("psi1_deg", "psi2_deg", "psi3_deg", "rot_rate")


def _grid_and_covariance(rng, n_grid=(21, 17)):
    a, o = np.meshgrid(np.linspace(0, 0.5, n_grid[0]), np.linspace(-3, 0, n_grid[1]), indexing="ij")
    P = np.column_stack([90 - 60 * a.ravel() * (1 + 0.2 * o.ravel()), 90 + 12 * a.ravel() * o.ravel(),
                         5 + 30 * np.exp(o.ravel()) + 4 * a.ravel(), 0.1 + 0.3 * np.exp(o.ravel())])
    L = np.diag([1.5, 1.2, 0.8, 0.01]) + 0.1 * np.tril(rng.normal(size=(4, 4)), -1) * [1, 1, 1, 0.01]
    return P, L @ L.T


@pytest.mark.parametrize("xi1_sign", ["unknown", "positive"])
def test_null_minima_equal_those_of_the_whole_surfaces(xi1_sign):
    rng = np.random.default_rng(4)
    P, C = _grid_and_covariance(rng)
    n_first = 17  # the grid's symmetric row
    # draws about a symmetric point and far from the grid, and draws near the psi1 = 90 deg fold,
    # where the two readings' chi2 are close and the mixture matters
    Y = np.concatenate([P[3] + rng.normal(size=(37, 4)) @ np.linalg.cholesky(C).T,
                        P[200] + 25 * rng.normal(size=(13, 4)),
                        np.column_stack([np.full(10, 90.0), P[5:15, 1:]])])
    dev = I._chi2_surfaces(P, NAMES, Y, C, xi1_sign)[0]
    first, overall = I._deviance_minima(I._readings(P, NAMES, C, xi1_sign), Y, n_first)
    np.testing.assert_array_equal(first, dev[:, :n_first].min(axis=1))
    np.testing.assert_array_equal(overall, dev.min(axis=1))


def test_the_mixture_bound_that_selects_the_candidates():
    # the deviance lies between min(c, cf) and min(c, cf) + 2 ln 2: the candidates' margin
    rng = np.random.default_rng(5)
    c, cf = rng.exponential(5, 10_000), rng.exponential(5, 10_000)
    m = np.minimum(c, cf)
    dev, _ = I._mixture(c.copy(), cf.copy())
    assert np.all(dev >= m - 1e-12) and np.all(dev <= m + 2 * np.log(2) + 1e-12)
    assert np.allclose(dev, -2 * np.log(0.5 * (np.exp(-c / 2) + np.exp(-cf / 2))), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("xi1_sign", ["unknown", "positive"])
def test_one_observation_whitened_directly_agrees_with_the_expansion(xi1_sign):
    rng = np.random.default_rng(6)
    P, C = _grid_and_covariance(rng)
    y = P[40] + rng.normal(size=4) * [2, 2, 1, 0.01]
    direct = I._chi2_surfaces(P, NAMES, y[None], C, xi1_sign)
    expanded = I._chi2_surfaces(P, NAMES, np.stack([y, y]), C, xi1_sign)
    for d, e in zip(direct, expanded):
        np.testing.assert_allclose(d[0], e[0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d[0], e[1], rtol=1e-9, atol=1e-9)


def test_vector_spline_gives_each_splines_values():
    rng = np.random.default_rng(7)
    a, lo = np.linspace(0, 0.5, 11), np.linspace(-3, 0, 9)
    splines = {n: RectBivariateSpline(a, lo, rng.normal(size=(11, 9)), kx=3, ky=3) for n in NAMES}
    fm = I.FamilyModel("f", "B", "alpha", a, lo, {}, 0, (0.0, 0.5), splines=splines)
    pa, po = rng.uniform(0, 0.5, 300), rng.uniform(-3, 0, 300)
    want = np.stack([splines[n].ev(pa, po) for n in NAMES], axis=-1)
    np.testing.assert_allclose(fm.at_points(NAMES, pa, po), want, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fm.at_points(NAMES[2:], pa, po), want[:, 2:], rtol=0, atol=1e-13)
    # splines on other knots are evaluated one by one, with the same answer
    splines["rot_rate"] = RectBivariateSpline(np.linspace(0, 0.5, 7), lo, rng.normal(size=(7, 9)))
    fm2 = I.FamilyModel("f", "B", "alpha", a, lo, {}, 0, (0.0, 0.5), splines=splines)
    want2 = np.stack([splines[n].ev(pa, po) for n in NAMES], axis=-1)
    np.testing.assert_array_equal(fm2.at_points(NAMES, pa, po), want2)
