"""Waveform-asymmetry inference from measured head-orientation observables (tilt angles psi, rotation period).

Model
-----
For one model family (xyz-model at one k, or kappa-model) the table gives the
observables m(a, o) on a grid of asymmetry a (B or kappa0) and out-of-plane amplitude
o (alpha or tau). Each observable is interpolated by a bicubic spline in
(a, log10 o) -- smooth, and log-spaced like the table. The measured observables y
(psi1, psi2, psi3 in degrees, optionally the head-rotation rate 1/dT_rot in
rotations per beat) have the covariance C estimated by `spermtrack.observables`
(block bootstrap over whole beats, calibrated by simulation: the estimators' sampling
error at few samples per beat is included, :mod:`spermtrack.observables.error_model`), to
which the table's own interpolation error is added (estimated from the table: the spline
through every other node against the nodes left out). The
likelihood is Gaussian, chi2(a, o) = (y - m)^T C^-1 (y - m), evaluated on a fine
grid over the whole table.

Sign of xi1. Lab data rarely know which way +xi1 points; flipping it flips xi2 as
well and maps (psi1, psi2) to (180 - psi1, 180 - psi2), which is also how a mirror
(negative) asymmetry looks. With ``xi1_sign="unknown"`` (default) the likelihood is
the equal mixture of the two readings, -2 ln L = -2 ln((exp(-chi2/2) + exp(-chi2_f/2)) / 2),
used as it is (no offset, no clipping): it depends on psi1 only through |psi1 - 90| (and on
the relative sign of psi1 - 90 and psi2 - 90, which a flip keeps).

Intervals are profile-likelihood intervals: {a : min_o chi2(a, o) - chi2_min <= q},
q the chi2(1) quantile of ``ci`` (2.71 for 90 %). Profiling rather than
marginalising keeps the interval independent of an arbitrary prior over the
log-spaced out-of-plane range, over much of which (alpha -> 0) psi hardly changes,
so a marginal interval would be decided by the prior rather than the data.

Verdict. The evidence against a symmetric beat is the likelihood-ratio statistic
LR = min_o chi2(0, o) - chi2_min. Its distribution under a symmetric beat is not a
textbook one: a = 0 is on the boundary of the table, and with the sign of xi1 unknown
the mixture likelihood is flat at a = 0 (LR = 0 for most symmetric cells). So the
reference distribution is simulated per track (``lr_reference="simulated"``, default):
observables are drawn from the best symmetric fit with the track's covariance and LR is
recomputed for each draw; p is the fraction of draws with LR at least the observed one. This
is done where the asymptotic p (below) is under 0.1, i.e. wherever it can decide the verdict,
and where the fine grid resolves the track's likelihood; otherwise the asymptotic p is
reported (a check by simulation finds the two agree above 0.1).
(``lr_reference="chi2"`` uses the asymptotic 1/2 chi2(0) + 1/2 chi2(1) of a boundary
parameter instead.) "asymmetric" when p < ``alpha_test`` (default 0.01); "symmetric" when
not, and the upper end of the interval
is below ``symmetric_margin`` (default 20 % of the table's asymmetry range: B 0.1,
kappa0 0.12); otherwise "undecided" (the data allow both a symmetric beat and a
relevant asymmetry).

Model weights. Each family's maximum likelihood (including the normalisation of its
covariance, which holds its own interpolation error) gives the weight
w_f = exp(-D_f / 2) / sum_g exp(-D_g / 2), D = -2 ln L_max (every family has two
parameters, so these are also the Akaike weights), in ``family_weight``; ``best_model``
marks the family with the largest weight (:func:`best_family`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import special, stats
from scipy.interpolate import NdBSpline, NearestNDInterpolator, RectBivariateSpline

from .._isolation import failure_status, map_isolated
from ..observables.bootstrap import track_rng
from ..parallel import one_thread

from .store import LUT, load

PSI = ["psi1_deg", "psi2_deg", "psi3_deg"]
PSI_MIN_SD = 1e-3  # deg: numerical safety only (noise-free input)
RATE_MIN_REL = 1e-4
SIMULATE_BELOW = 0.1  # simulate the reference where the asymptotic p is below this (where the verdict is made)
RESULT_COLUMNS = [
    "track_id", "model", "lut_status", "asymmetry_param", "asymmetry", "asymmetry_lo", "asymmetry_hi",
    "out_of_plane_param", "out_of_plane", "out_of_plane_lo", "out_of_plane_hi", "verdict", "evidence",
    "lr_symmetric", "p_symmetric", "chi2_min", "n_observables", "gof_p", "best_model",
    "psi1_deg", "psi1_deg_se", "psi2_deg", "psi2_deg_se", "psi3_deg", "psi3_deg_se", "dT_rot_beats",
    "observables_used", "family_weight",
]


@dataclass
class FamilyModel:
    """One family of a LUT, interpolated on a fine (asymmetry, log10 out-of-plane) grid.

    Attributes
    ----------
    a, log_o : ndarray
        Fine-grid axes (asymmetry; log10 of the out-of-plane parameter).
    pred : dict
        Observable -> (len(a), len(log_o)) predictions: psi1_deg, psi2_deg, psi3_deg (deg),
        rot_rate (rotations per beat, 1/dT_rot).
    """

    family: str
    a_name: str
    o_name: str
    a: np.ndarray
    log_o: np.ndarray
    pred: dict
    n_failed: int
    a_range: tuple
    interp_sd: dict = field(default_factory=dict)
    splines: dict = field(default_factory=dict)

    def predict(self, names, a: np.ndarray, log_o: np.ndarray) -> np.ndarray:
        """Spline predictions of ``names`` on the grid ``a`` x ``log_o`` -> (len(a) * len(log_o), m)."""
        return np.stack([self.splines[n](a, log_o).ravel() for n in names], axis=-1)

    def at_points(self, names: tuple, a: np.ndarray, log_o: np.ndarray) -> np.ndarray:
        """Spline predictions of ``names`` at the points ``(a[i], log_o[i])`` -> (len(a), m).

        The splines of one family share their knots (one grid), so the B-spline basis is
        computed once for every observable (one vector-valued spline, cached per set of names);
        the values are those of each spline's own evaluation to round-off (1e-15).
        """
        cache = self.__dict__.setdefault("_vector_splines", {})
        if names not in cache:
            tx, ty, _ = self.splines[names[0]].tck
            kx, ky = self.splines[names[0]].degrees
            same = all(np.array_equal(self.splines[n].tck[0], tx) and np.array_equal(self.splines[n].tck[1], ty)
                       and tuple(self.splines[n].degrees) == (kx, ky) for n in names)
            cache[names] = None
            if same:
                coef = [self.splines[n].tck[2].reshape(len(tx) - kx - 1, len(ty) - ky - 1) for n in names]
                cache[names] = NdBSpline((tx, ty), np.stack(coef, axis=-1), (kx, ky))
        vector = cache[names]
        if vector is None:  # splines on different knots: one at a time
            return np.stack([self.splines[n].ev(a, log_o) for n in names], axis=-1)
        return vector(np.column_stack([a, log_o]))

    def stacked(self, names: tuple) -> np.ndarray:
        """Predictions of ``names`` as one (G, m) array (cached: tracks share observable sets)."""
        cache = self.__dict__.setdefault("_stacked", {})
        if names not in cache:
            cache[names] = np.stack([self.pred[n].ravel() for n in names], axis=-1)
        return cache[names]

    @classmethod
    def from_lut(cls, lut: LUT, family: str, n_fine: tuple[int, int] = (81, 97)) -> "FamilyModel":
        g = lut.grid(family)
        d = lut.family(family)
        na, no = g.asymmetry.size, g.out_of_plane.size
        if na < 2 or no < 2:
            raise ValueError(f"LUT family {family}: need at least 2 points on each axis to interpolate")
        if len(d) != na * no:
            raise ValueError(f"LUT family {family}: {len(d)} rows for a {na}x{no} grid")
        lo = np.log10(g.out_of_plane)
        ok = (d["status"] == "ok").to_numpy()
        columns = {c: d[c].to_numpy(float) for c in PSI if c in d}
        with np.errstate(divide="ignore"):
            columns["rot_rate"] = 1.0 / d["dT_rot_beats"].to_numpy(float)  # inf period -> rate 0
        A, O = np.meshgrid(g.asymmetry, lo, indexing="ij")
        pts = np.column_stack([A.ravel(), O.ravel()])
        fa = np.linspace(g.asymmetry[0], g.asymmetry[-1], n_fine[0])
        fo = np.linspace(lo[0], lo[-1], n_fine[1])
        pred, interp_sd, splines = {}, {}, {}
        for name, v in columns.items():
            good = ok & np.isfinite(v)
            if not good.any():
                continue
            if not good.all():  # failed points: fill from the nearest computed neighbour
                v = np.where(good, v, NearestNDInterpolator(pts[good], v[good])(pts))
            spl = RectBivariateSpline(g.asymmetry, lo, v.reshape(na, no), kx=min(3, na - 1), ky=min(3, no - 1))
            pred[name] = spl(fa, fo)
            splines[name] = spl
            interp_sd[name] = _interpolation_error(g.asymmetry, lo, v.reshape(na, no), relative=name == "rot_rate")
        return cls(family, g.asymmetry_name, g.out_of_plane_name, fa, fo, pred, int((~ok).sum()),
                   (float(g.asymmetry[0]), float(g.asymmetry[-1])), interp_sd, splines)


def _interpolation_error(a: np.ndarray, lo: np.ndarray, v: np.ndarray, relative: bool = False) -> float:
    """RMS interpolation error of the table's bicubic spline, estimated from the table itself.

    The spline through every other node is compared with the values at the nodes it leaves
    out; a cubic spline's error falls as the fourth power of the node spacing, so the full
    table's error is that difference over 16. ``relative``: as a fraction of the value
    (rotation rate). 0 when the table is too small to thin out.
    """
    if len(a) < 7 or len(lo) < 7:
        return 0.0
    spl = RectBivariateSpline(a[::2], lo[::2], v[::2, ::2], kx=3, ky=3)
    err = spl(a, lo) - v
    if relative:
        err = err / np.maximum(np.abs(v), 1e-12)
    left_out = np.ones(v.shape, bool)
    left_out[::2, ::2] = False
    e = err[left_out]
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e**2)) / 16.0) if len(e) else 0.0


def _profile_interval(x: np.ndarray, prof: np.ndarray, level: float) -> tuple[float, float, float]:
    """ML estimate (parabolic refinement) and the profile interval {prof - min <= level} on axis x."""
    k = int(np.argmin(prof))
    best = x[k]
    if 0 < k < len(x) - 1:
        (x0, x1, x2), (f0, f1, f2) = x[k - 1:k + 2], prof[k - 1:k + 2]
        den = (x1 - x0) * (f1 - f2) - (x1 - x2) * (f1 - f0)
        if den != 0:  # vertex of the parabola through the three points (any spacing)
            v = x1 - 0.5 * ((x1 - x0) ** 2 * (f1 - f2) - (x1 - x2) ** 2 * (f1 - f0)) / den
            best = float(np.clip(v, x0, x2))
    rel = prof - prof[k]
    inside = np.flatnonzero(rel <= level)
    i, j = inside[0], inside[-1]

    def cross(i_out, i_in):
        r0, r1 = rel[i_out] - level, rel[i_in] - level
        return x[i_in] + (x[i_out] - x[i_in]) * (r1 / (r1 - r0)) if r1 != r0 else x[i_in]

    lo = x[0] if i == 0 else cross(i - 1, i)
    hi = x[-1] if j == len(x) - 1 else cross(j + 1, j)
    return float(best), float(min(lo, best)), float(max(hi, best))


def _measurement(row, use_rate: bool, psi_floor: float | None, rate_rel_floor: float | None, default_psi_se: float,
                 interp_sd: dict | None = None):
    """Observed vector, covariance, names and notes for one track.

    The variance of each observable is its standard error squared plus the table's
    interpolation error ``interp_sd`` squared; ``psi_floor`` / ``rate_rel_floor`` (when not None)
    add a fixed floor in quadrature as well.
    """
    names, y, var, notes = [], [], [], []
    isd = interp_sd or {}
    for c in PSI:
        v = float(row.get(c, np.nan))
        if np.isfinite(v):
            se = float(row.get(c + "_se", np.nan))
            if not np.isfinite(se):
                se = default_psi_se
                notes.append(f"{c[:4]} uncertainty unknown, assumed {default_psi_se:g} deg")
            names.append(c)
            y.append(v)
            var.append(se**2 + (psi_floor or 0.0) ** 2 + isd.get(c, 0.0) ** 2 + PSI_MIN_SD**2)
    C = np.diag(var) if var else np.zeros((0, 0))
    idx = {n: i for i, n in enumerate(names)}
    for a, b in (("psi1", "psi2"), ("psi1", "psi3"), ("psi2", "psi3")):
        cov = float(row.get(f"cov_{a}_{b}", np.nan))
        ia, ib = idx.get(f"{a}_deg"), idx.get(f"{b}_deg")
        if ia is not None and ib is not None and np.isfinite(cov):
            C[ia, ib] = C[ib, ia] = cov
    if use_rate:
        dT, dT_se = float(row.get("dT_rot_beats", np.nan)), float(row.get("dT_rot_beats_se", np.nan))
        if np.isfinite(dT) and dT > 0 and np.isfinite(dT_se):
            rate = 1.0 / dT
            names.append("rot_rate")
            y.append(rate)
            C = np.pad(C, ((0, 1), (0, 1)))
            rel2 = (rate_rel_floor or 0.0) ** 2 + isd.get("rot_rate", 0.0) ** 2 + RATE_MIN_REL**2
            C[-1, -1] = (dT_se / dT**2) ** 2 + rel2 * rate**2
    if len(names) > 1:  # keep the covariance positive definite (bootstrap covariances may not be)
        w, V = np.linalg.eigh(C)
        C = (V * np.maximum(w, 1e-6 * w.max())) @ V.T
    return names, np.asarray(y, float), C, notes


def _flip_jacobian(names) -> np.ndarray:
    return np.array([-1.0 if n in ("psi1_deg", "psi2_deg") else 1.0 for n in names])


@functools.lru_cache(maxsize=64)
def _whitening_of(key: bytes, m: int) -> np.ndarray:
    C = np.frombuffer(key).reshape(m, m)
    W = np.linalg.inv(np.linalg.cholesky(C)).T
    W.flags.writeable = False
    return W


def _whitening(C: np.ndarray) -> np.ndarray:
    """``W`` with ``z = (y - m) @ W`` white for covariance ``C`` (cached: a track's profiles share it)."""
    C = np.ascontiguousarray(C, dtype=float)
    return _whitening_of(C.tobytes(), C.shape[0])


def _readings(P: np.ndarray, names, C: np.ndarray, xi1_sign: str) -> list:
    """Per-track constants of the deviance on the grid ``P`` (G, m), one entry per reading of the
    observations: ``(J, W, -2 (PW)^T, |PW|^2)`` with ``J`` the flip (None: as measured) and ``W`` the
    whitening. With an unknown xi1 sign the flip maps psi1,2 -> 180 - psi1,2 and their
    covariances with psi3 change sign: W -> J W."""
    W = _whitening(C)
    out = []
    for J in [None] + ([_flip_jacobian(names)] if _flips(names, xi1_sign) else []):
        Wv = W if J is None else J[:, None] * W
        PW = P @ Wv
        out.append((J, Wv, -2.0 * PW.T, np.einsum("gi,gi->g", PW, PW)))
    return out


def _flips(names, xi1_sign: str) -> bool:
    return xi1_sign == "unknown" and "psi1_deg" in names


def _as_read(Y: np.ndarray, J: np.ndarray | None) -> np.ndarray:
    """Observations ``Y`` (..., m) in a reading: as measured (``J`` None), or flipped, psi1,2 -> 180 - psi1,2."""
    return Y if J is None else np.where(J < 0, 180.0 - Y, Y)


def _chi2(reading, Y: np.ndarray) -> np.ndarray:
    """chi2 (K, G) of observations ``Y`` (K, m) in one reading, as ``|yW|^2 - 2 yW.PW + |PW|^2``
    (many observation vectors cost one matrix product), clipped at 0."""
    J, Wv, m2PWt, pp = reading
    YW = _as_read(Y, J) @ Wv
    out = YW @ m2PWt  # (K, G), filled in place: these surfaces are the inference's hot path
    out += np.einsum("ki,ki->k", YW, YW)[:, None]
    out += pp[None, :]
    return np.maximum(out, 0.0, out=out)


def _mixture(c: np.ndarray, cf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(dev, m)``: -2 ln of the equal mixture 0.5 (exp(-c/2) + exp(-cf/2)) of the two readings'
    chi2 (written into ``cf``) and m = min(c, cf). One term is exp(0), so the deviance is
    m + 2 ln 2 - 2 log1p(exp(-|c - cf| / 2)): between m and m + 2 ln 2."""
    m = np.minimum(c, cf)
    gap = np.abs(np.subtract(c, cf, out=cf), out=cf)
    gap *= -0.5
    dev = np.log1p(np.exp(gap, out=gap), out=gap)
    dev *= -2.0
    dev += m + 2.0 * np.log(2.0)
    return dev, m


def _chi2_surfaces(P: np.ndarray, names, Y: np.ndarray, C: np.ndarray, xi1_sign: str):
    """-2 ln L (up to a constant) on the grid ``P`` (G, m) for observations ``Y`` (K, m).

    Returns ``(dev, best)`` (K, G): ``dev`` the deviance used for estimates and tests (with an
    unknown xi1 sign the equal mixture of the two readings, unclipped), ``best`` the chi2 of
    the better reading (for the goodness of fit). One observation (a track's own surfaces and
    profiles) is whitened directly, ``|(p - y) W|^2``; many (the simulated draws) are expanded
    (:func:`_chi2`).
    """
    if len(Y) == 1:
        W = _whitening(C)
        z = (P - Y[0]) @ W
        c = np.einsum("gi,gi->g", z, z)[None]
        if not _flips(names, xi1_sign):
            return c, c
        J = _flip_jacobian(names)
        z = (P - _as_read(Y[0], J)) @ (J[:, None] * W)
        cf = np.einsum("gi,gi->g", z, z)[None]
    else:
        readings = _readings(P, names, C, xi1_sign)
        c = _chi2(readings[0], Y)
        if len(readings) == 1:
            return c, c
        cf = _chi2(readings[1], Y)
    return _mixture(c, cf)


#: Draws evaluated together by :func:`_deviance_minima`: their surfaces (2 x 10 x 7,857 values) stay
#: in the CPU cache through every step, instead of a pass through memory per step.
MINIMA_BLOCK = 10


def _deviance_minima(readings: list, Y: np.ndarray, n_first: int) -> tuple[np.ndarray, np.ndarray]:
    """Minima (K,) of the deviance of observations ``Y`` (K, m) over the grid's first ``n_first``
    points and over the whole grid: the values :func:`_chi2_surfaces` gives, at a fraction of the cost.

    With two readings the deviance lies between m = min(c, cf) and m + 2 ln 2, so its minimum is
    at a point whose m is within 2 ln 2 of the smallest m: the mixture is formed only there (and
    on the first points), and it is the same elementwise formula, so the minima are the same numbers.
    """
    first, overall = np.empty(len(Y)), np.empty(len(Y))
    for s in range(0, len(Y), MINIMA_BLOCK):
        Yb = Y[s:s + MINIMA_BLOCK]
        c = _chi2(readings[0], Yb)
        if len(readings) == 1:
            first[s:s + len(Yb)], overall[s:s + len(Yb)] = c[:, :n_first].min(axis=1), c.min(axis=1)
            continue
        cf = _chi2(readings[1], Yb)
        first[s:s + len(Yb)] = _mixture(c[:, :n_first].copy(), cf[:, :n_first].copy())[0].min(axis=1)
        lowest = np.minimum(c.min(axis=1), cf.min(axis=1))
        # a margin far above round-off: a candidate too many never changes the minimum
        thr = (lowest + 2.0 * np.log(2.0) + 1e-9 * (1.0 + np.abs(lowest)))[:, None]
        near = np.less_equal(c, thr)
        near |= np.less_equal(cf, thr)
        flat = np.flatnonzero(near)
        best = np.full(len(Yb), np.inf)
        np.minimum.at(best, flat // c.shape[1], _mixture(c.ravel()[flat], cf.ravel()[flat])[0])
        overall[s:s + len(Yb)] = best
    return first, overall


def _chi2_surface(fm: FamilyModel, names, y, C, xi1_sign: str) -> tuple[np.ndarray, np.ndarray]:
    shape = (fm.a.size, fm.log_o.size)
    dev, best = _chi2_surfaces(fm.stacked(tuple(names)), names, y[None, :], C, xi1_sign)
    return dev[0].reshape(shape), best[0].reshape(shape)


def _profile_at(fm: FamilyModel, names, y, C, xi1_sign, axis: int, fixed: np.ndarray, centre: np.ndarray,
                init: np.ndarray, n: int = 9, passes: int = 12, tol: float = 1e-3, which: int = 0) -> np.ndarray:
    """Profile deviance at parameter values ``fixed``: the minimum over the other parameter,
    found on ever finer local grids of the spline about ``centre`` (start value ``init``).

    ``axis=1``: ``fixed`` are asymmetries, minimised over log10 out-of-plane; ``axis=0`` the reverse.
    ``which``: 0 = the deviance used for the estimates, 1 = the better reading (goodness of fit).
    Each pass narrows the local grid fourfold; a value is final once the deviance varies by less
    than ``tol`` across its local grid (at least 3 passes, at most ``passes``: 1e-7 of the
    fine-grid step). A
    precise observable (the rotation rate of a long track, relative error ~1e-5) makes the
    likelihood a valley ~1e-4 decades wide in the out-of-plane parameter: three passes
    (resolution 1/64 of the step, ~5e-4 decades) left profile values up to ~13 too high,
    which inflated the likelihood ratio of symmetric cells. (A pass that finds no lower point
    does not mean convergence: its grid may straddle the valley; a flat grid does.)
    """
    other = fm.log_o if axis == 1 else fm.a
    step = other[1] - other[0]
    prof, c = init.astype(float).copy(), centre.astype(float).copy()
    active = np.arange(len(prof))  # rows still being narrowed
    for i in range(passes):
        ca, fa = c[active], np.asarray(fixed)[active]
        g = np.clip(ca[:, None] + np.linspace(-step, step, n)[None, :], other[0], other[-1])  # (K, n)
        f = np.broadcast_to(fa[:, None], g.shape)
        Ag, Og = (f, g) if axis == 1 else (g, f)
        P = fm.at_points(tuple(names), Ag.ravel(), Og.ravel())
        d = _chi2_surfaces(P, names, y[None, :], C, xi1_sign)[which][0].reshape(g.shape)
        k = np.argmin(d, axis=1)
        dk = d[np.arange(len(k)), k]
        better = dk < prof[active]
        prof[active] = np.where(better, dk, prof[active])
        c[active] = np.where(better, g[np.arange(len(k)), k], ca)
        step = 2 * step / (n - 1)
        with np.errstate(invalid="ignore"):
            spread = np.where(np.isfinite(d).all(axis=1), d.max(axis=1) - d.min(axis=1), 0.0)
        if i >= 2:
            active = active[spread >= tol]  # flat across its local grid: known to within tol
            if not len(active):
                break
    return prof


def _scan_start(fm: FamilyModel, names, y, C, xi1_sign, axis: int, fixed: np.ndarray,
                which: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Start values for :func:`_profile_at` at parameter values ``fixed`` between fine-grid nodes: the
    deviance scanned along the whole other axis of the fine grid -> (argmin, min)."""
    other = fm.log_o if axis == 1 else fm.a
    xu, inv = np.unique(fixed, return_inverse=True)  # tensor-grid evaluation needs ascending values

    def grid(nm):
        return fm.splines[nm](xu, other) if axis == 1 else fm.splines[nm](other, xu).T

    P = np.stack([grid(nm).ravel() for nm in names], axis=-1)
    d = _chi2_surfaces(P, names, y[None, :], C, xi1_sign)[which][0].reshape(len(xu), len(other))[inv]
    return other[np.argmin(d, axis=1)], d.min(axis=1)


def _refined_profile(fm: FamilyModel, names, y, C, xi1_sign, dev: np.ndarray, axis: int,
                     zoom: int = 41, which: int = 0, level: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Profile of the deviance along one parameter, refined between fine-grid nodes.

    ``axis=1``: the asymmetry profile (minimum over the out-of-plane parameter at every
    asymmetry), ``axis=0`` the out-of-plane one. The grid's step in the profiled-out
    parameter, and near the minimum in the profiled one, would otherwise inflate or
    quantise the profile of precise tracks. Returns the parameter values (the fine-grid
    nodes plus ``zoom`` points within two steps of the minimum) and the profile there;
    with ``level``, also the points of a 7-per-gap scan between nodes that fall inside the
    interval {profile - min <= level}, and 15 points between each end of the interval and
    its outer neighbour.
    """
    x = fm.a if axis == 1 else fm.log_o
    other = fm.log_o if axis == 1 else fm.a
    arg = other[np.argmin(dev, axis=axis)]
    prof = _profile_at(fm, names, y, C, xi1_sign, axis, x, arg, dev.min(axis=axis), which=which)
    k = int(np.argmin(prof))
    h = x[1] - x[0]
    xs = np.clip(np.linspace(x[k] - 2 * h, x[k] + 2 * h, zoom), x[0], x[-1])

    def profile_between(xv):  # between nodes: local searches started from a scan of the whole other axis
        start, init = _scan_start(fm, names, y, C, xi1_sign, axis, xv, which)
        return _profile_at(fm, names, y, C, xi1_sign, axis, xv, start, init, which=which)

    ps = profile_between(xs)

    def merged(xa, pa, xb, pb):
        xx, pp = np.concatenate([xa, xb]), np.concatenate([pa, pb])
        order = np.argsort(xx, kind="stable")
        xx, pp = xx[order], pp[order]
        keep = np.r_[True, np.diff(xx) > 1e-12]
        return xx[keep], pp[keep]

    xx, pp = merged(x, prof, xs, ps)
    if level is not None:
        # parts of the interval between two fine-grid nodes that are both outside it (a steep
        # observable: psi3 of a kappa beat changes by ~1 deg between tau nodes, more than its
        # interval is wide): scan 7 points inside each such gap and keep those inside
        t = np.linspace(0, 1, 9)[1:-1]
        rel = prof - pp.min()
        out = rel > level
        # (only gaps next to a node within 25 levels of the minimum: a hidden part of the interval sits
        # between nodes the observable's slope carries just past it, not in the far tails)
        gaps = np.flatnonzero(out[:-1] & out[1:] & (np.minimum(rel[:-1], rel[1:]) < 25 * level))
        xd = (x[gaps, None] + (x[gaps + 1] - x[gaps])[:, None] * t[None, :]).ravel()
        cd, pd_ = _scan_start(fm, names, y, C, xi1_sign, axis, xd, which)
        hit = pd_ - pp.min() <= level
        if hit.any():
            xh = xd[hit]
            xx, pp = merged(xx, pp, xh, _profile_at(fm, names, y, C, xi1_sign, axis, xh, cd[hit], pd_[hit], which=which))
        # the interval ends: the profile between the last point inside and the first outside, resolved
        # (a steep observable, e.g. psi3 against tau of a kappa beat, makes linear interpolation of the
        # coarse profile cut the interval short)
        inside = np.flatnonzero(pp - pp.min() <= level)
        ends = [(inside[0] - 1, inside[0]), (inside[-1], inside[-1] + 1)]
        xe = [np.linspace(xx[i], xx[j], 17)[1:-1] for i, j in ends if 0 <= i and j < len(xx)]
        if xe:
            # start from a scan of the whole other axis: between nodes its best value may jump (psi3 is
            # not monotonic in tau), beyond the reach of a local search from the nearest node's
            xe_all = np.concatenate(xe)
            xx, pp = merged(xx, pp, xe_all, profile_between(xe_all))
    return xx, pp


def _boundary_tail(lr: float, dof: float | None) -> float:
    """Asymptotic p of a boundary likelihood ratio, 1/2 P(chi2_1 > lr); with standard errors of
    ``dof`` degrees of freedom (variance-matched Student t) 1/2 P(F(1, dof) > lr dof / (dof - 2))."""
    if lr <= 0:
        return 1.0
    if dof is None or not np.isfinite(dof):
        return float(0.5 * special.chdtrc(1, lr))
    return float(0.5 * stats.f.sf(lr * dof / (dof - 2.0), 1, dof))


def se_dof(row) -> float | None:
    """Degrees of freedom of a track's bootstrap standard errors: its number of blocks - 1.

    From the track's whole beats (``n_samples``, ``fps``, ``beat_frequency_hz``) and the block
    layout of :func:`spermtrack.observables.sampling.block_layout` (the default ``max_blocks``);
    at least 3. None where the row does not say.
    """
    from ..observables.error_model import samples_per_beat
    from ..observables.sampling import block_layout, whole_beat_window

    try:
        n, spb = int(row.get("n_samples")), samples_per_beat(row)
    except (TypeError, ValueError):
        return None
    if not (np.isfinite(spb) and spb > 0 and n > 1):
        return None
    K, _ = whole_beat_window(n, np.array([spb]))
    nb = block_layout(K)[1]
    return float(max(int(nb[0]) - 1, 3))


def _null_p_value(fm: FamilyModel, names, y, C, xi1_sign, prof_a0: np.ndarray, lr: float, rng,
                  n_max: int, chunk: int = 100, thin: int = 1, dof: float | None = None) -> tuple[float, int]:
    """Simulated p-value of ``lr`` under a symmetric beat: draws about the best symmetric fit.

    Draws come in chunks of ``chunk`` until the answer is clear (10 draws at least as large,
    or none and ``lr`` beyond 1.5 times the largest drawn) or ``n_max`` draws are used.
    Returns ``(p, n_draws)`` with ``p = (1 + k) / (1 + n)`` for ``k`` draws at least as large; with
    none, the asymptotic tail probability where it is below that bound ``1 / (1 + n)``.

    ``dof``: the covariance ``C`` is itself estimated (a bootstrap over ``dof + 1`` blocks), so the
    draws are multivariate Student t with ``dof`` degrees of freedom scaled to covariance ``C``
    (each draw's normal deviate times ``sqrt((dof - 2) / chi2_dof)``): the measured errors have
    those heavier tails (held-out symmetric cells: |error| / se > 2.58 in 1.3-1.8 % of tracks,
    not 1 %), and a normal reference put the false-positive rate at 2.2 % for a 1 % test.
    None: normal draws (a known covariance).
    """
    P = fm.stacked(tuple(names))
    na, no = fm.a.size, fm.log_o.size
    y0 = P.reshape(na, no, -1)[0, int(np.argmin(prof_a0))]
    Pt = P.reshape(na, no, -1)[::thin, ::thin]  # optionally a coarser grid
    na, no = Pt.shape[:2]
    P = Pt.reshape(na * no, -1)
    d_obs = _chi2_surfaces(P, names, y[None, :], C, xi1_sign)[0].reshape(na, no)
    lr_grid = float(d_obs[0].min() - d_obs.min())
    if abs(lr_grid - lr) > max(1.0, 0.1 * lr):
        # the grid does not resolve this track's likelihood (a very precise observable, e.g. dT_rot):
        # grid-based draws would not be comparable; the asymptotic reference is used
        return _boundary_tail(lr, dof), 0
    lr = lr_grid
    L = np.linalg.cholesky(C)
    readings = _readings(P, names, C, xi1_sign)
    k = n = 0
    top = 0.0
    while n < n_max:
        Y = rng.standard_normal((chunk, len(y0))) @ L.T
        if dof is not None and np.isfinite(dof):
            Y *= np.sqrt((dof - 2.0) / rng.chisquare(dof, (chunk, 1)))
        Y += y0[None, :]
        first, overall = _deviance_minima(readings, Y, no)  # the symmetric row (a = 0) first
        lr_null = first - overall
        k += int((lr_null >= lr - 1e-9).sum())
        n += chunk
        top = max(top, float(lr_null.max()))
        if k >= 10 or (k == 0 and lr > 1.5 * top):
            break
    if k == 0:
        # no draw reached lr: the draws only bound p below 1 / (1 + n) (0.0099 after 100 draws, right at
        # the usual 1 % level); the asymptotic tail, far out where lr lies, is the better estimate
        return min(1.0 / (1 + n), _boundary_tail(lr, dof)), n
    return (1 + k) / (1 + n), n


def _used(names, xi1_sign) -> str:
    out = []
    for n in names:
        if n == "psi1_deg":
            out.append("|psi1-90|" if xi1_sign == "unknown" else "psi1")
        elif n == "rot_rate":
            out.append("dT_rot")
        else:
            out.append(n.replace("_deg", ""))
    return ",".join(out)


def infer(observables: pd.DataFrame, lut: LUT | str | None = None, models=None, *, ci: float = 0.9,
          xi1_sign: str = "unknown", use_dT_rot: str | bool = "auto", model_sigma_deg: float | None = None,
          dT_rot_rel_sigma: float | None = None, default_psi_se_deg: float = 3.0, alpha_test: float = 0.01,
          symmetric_margin: float | None = None, gof_threshold: float = 1e-3,
          n_fine: tuple[int, int] = (81, 97), lr_reference: str = "simulated", n_null: int = 2000,
          lr_se_dof: str | None = "blocks", seed: int = 0) -> pd.DataFrame:
    """Infer waveform asymmetry per track and model family from measured observables.

    Parameters
    ----------
    observables : pandas.DataFrame
        Output of :func:`spermtrack.observables.estimate` (one row per track): ``psi1_deg``..
        ``psi3_deg`` with ``_se`` and ``cov_*`` (deg, deg^2), ``orientation``, ``status``,
        ``dT_rot_beats`` (+ ``_se``), ``beat_frequency_source``.
    lut : LUT or path, optional
        Lookup table; None uses the bundled default.
    models : str or list of str, optional
        Families to use: family labels (``"xyz-k2pi"``, ``"kappa"``) or model names (``"xyz"``
        selects every xyz family). None: all families in the table.
    ci : float
        Coverage of the profile-likelihood intervals (0.9).
    xi1_sign : {"unknown", "known"}
        Whether +xi1 of the data is known to match the model's (see module notes).
    use_dT_rot : "auto", True or False
        Use the head-rotation period as an extra observable. "auto": when the beat frequency came
        from the file's metadata (``beat_frequency_source == "meta"``), so ``dT_rot_beats`` is not
        an estimate built on an estimate. Never for e3-only tracks: their roll per beat is known
        only modulo one turn, so the period may be an alias.
    model_sigma_deg : float, optional
        Fixed model-error floor added (in quadrature) to each psi uncertainty, deg. None (default):
        none (the observables' standard errors are calibrated; the table's interpolation error is
        always added).
    dT_rot_rel_sigma : float, optional
        Fixed relative floor on the rotation rate (None: none).
    default_psi_se_deg : float
        psi uncertainty assumed when the observables give none (said in ``lut_status``).
    alpha_test : float
        Significance level of the symmetric-beat test.
    symmetric_margin : float, optional
        Asymmetry below which a beat counts as symmetric (default: 20 % of the table range).
    gof_threshold : float
        Goodness-of-fit p-value below which the data are reported "off the table" for that family.
    n_fine : (int, int)
        Fine-grid size (asymmetry x log out-of-plane) the likelihood is evaluated on.
    lr_reference : {"simulated", "chi2"}
        Reference distribution of the symmetric-beat test (see module notes).
    n_null : int
        Most draws per track and family for the simulated reference (fewer when clear early).
    lr_se_dof : {"blocks", None}
        Whether the simulated reference allows for the standard errors being estimated:
        "blocks" (default) draws Student t with the track's bootstrap degrees of freedom
        (:func:`se_dof`: number of bootstrap blocks - 1, 19-39 for tracks of 20 or more beats);
        None draws normal (the covariance taken as known).
    seed : int
        Seed of the simulated reference (each track's draws depend on ``seed`` and its id).

    Returns
    -------
    pandas.DataFrame
        One row per track per family, columns :data:`RESULT_COLUMNS`: ``asymmetry`` (B, or kappa0
        in 1/L) and ``out_of_plane`` (alpha, or tau in 1/L), each with ``_lo/_hi`` (profile
        interval at ``ci``), ``verdict`` ("symmetric" | "asymmetric" | "undecided"), ``evidence``
        (plain text), ``lr_symmetric`` / ``p_symmetric`` (test of asymmetry = 0), ``chi2_min``,
        ``gof_p``, ``best_model`` (the family with the largest weight), the psi used (deg),
        ``observables_used`` and ``family_weight`` (likelihood weight of the family among those
        fitted to the track; NaN where the family could not be fitted). ``lut_status`` is "ok" or
        a plain-language reason.
    """
    if xi1_sign not in ("unknown", "known"):
        raise ValueError("xi1_sign must be 'unknown' or 'known'")
    if lr_reference not in ("simulated", "chi2"):
        raise ValueError("lr_reference must be 'simulated' or 'chi2'")
    if lr_se_dof not in ("blocks", None):
        raise ValueError("lr_se_dof must be 'blocks' or None")
    if not isinstance(lut, LUT):
        lut = load(lut)

    families = select_families(lut, models)
    fms = {f: FamilyModel.from_lut(lut, f, n_fine) for f in families}
    level = float(stats.chi2.ppf(ci, 1))
    lr_crit = float(stats.chi2.isf(2 * alpha_test, 1))
    with one_thread():  # small matrices: one BLAS thread is faster, and the same in every process
        rows = _infer_rows(observables, fms, seed, xi1_sign, use_dT_rot, model_sigma_deg, dT_rot_rel_sigma,
                           default_psi_se_deg, level, lr_crit, symmetric_margin, gof_threshold, lr_reference,
                           n_null, alpha_test, lr_se_dof)
    out = pd.DataFrame(rows, columns=RESULT_COLUMNS)
    out.attrs["units"] = {"asymmetry": "B: -, kappa0: 1/L", "out_of_plane": "alpha: -, tau: 1/L",
                          "psi1_deg": "deg", "psi2_deg": "deg", "psi3_deg": "deg", "dT_rot_beats": "beat"}
    out.attrs["lut"] = {"path": str(lut.path) if lut.path else None, "content_hash": lut.meta.get("content_hash"),
                        "ci": ci, "alpha_test": alpha_test, "lr_reference": lr_reference,
                        "model_sigma_deg": model_sigma_deg}
    return out


def _infer_rows(observables: pd.DataFrame, fms: dict, seed, xi1_sign, use_dT_rot, model_sigma_deg, dT_rot_rel_sigma,
                default_psi_se_deg, level, lr_crit, symmetric_margin, gof_threshold, lr_reference, n_null,
                alpha_test, lr_se_dof) -> list[dict]:
    """Result rows of every track against every family (:func:`infer`'s loop), with the family weights."""
    rows: list[dict] = []
    for row in observables.to_dict(orient="records"):
        track_rows = []
        for fam, fm in fms.items():
            rng = track_rng(seed, f"{row.get('track_id')}|{fam}")
            track_rows += map_isolated(  # one failing (track, family) fit is that row's lut_status
                lambda fm: _infer_one(row, fm, xi1_sign, use_dT_rot, model_sigma_deg, dT_rot_rel_sigma,
                                      default_psi_se_deg, level, lr_crit, symmetric_margin, gof_threshold,
                                      lr_reference, n_null, alpha_test, rng, lr_se_dof),
                [fm], lambda fm, exc: {**dict.fromkeys(RESULT_COLUMNS, np.nan), "track_id": row.get("track_id"),
                                       "model": fm.family, "lut_status": failure_status(exc), "verdict": "undecided",
                                       "_deviance": np.nan})
        dev = np.array([r.pop("_deviance") for r in track_rows], float)
        w = family_weights(dev)
        best = int(np.nanargmax(w)) if np.isfinite(w).any() else -1
        for i, r in enumerate(track_rows):
            r["best_model"] = i == best
            r["family_weight"] = w[i]
        rows.extend(track_rows)
    return rows


def family_weights(deviance: np.ndarray) -> np.ndarray:
    """Likelihood (Akaike) weights ``exp(-D/2) / sum exp(-D/2)`` of families with deviances ``D`` (NaN: not fitted)."""
    d = np.asarray(deviance, float)
    ok = np.isfinite(d)
    w = np.full(d.shape, np.nan)
    if ok.any():
        e = np.exp(-0.5 * (d[ok] - d[ok].min()))
        w[ok] = e / e.sum()
    return w


def best_family(results: pd.DataFrame) -> pd.DataFrame:
    """One row per track: the family with the largest ``family_weight`` (the first row where none was fitted)."""
    w = results["family_weight"].fillna(-1.0)
    idx = w.groupby(results["track_id"], sort=False).idxmax()
    return results.loc[idx.to_numpy()].reset_index(drop=True)


def select_families(lut: LUT, models) -> list[str]:
    """Family labels of ``lut`` selected by ``models`` (labels or model names; None: all)."""
    if models is None:
        return lut.families
    if isinstance(models, str):
        models = [m.strip() for m in models.split(",") if m.strip()]
    chosen = []
    for m in models:
        hits = [f for f in lut.families if f == m or f.split("-")[0] == m]
        if not hits:
            raise ValueError(f"model {m!r} is not in the LUT (families: {', '.join(lut.families)})")
        chosen += [h for h in hits if h not in chosen]
    return chosen


def _infer_one(row, fm: FamilyModel, xi1_sign, use_dT_rot, psi_floor, rate_floor, default_se, level, lr_crit,
               symmetric_margin, gof_threshold, lr_reference="chi2", n_null=2000, alpha_test=0.01,
               rng=None, lr_se_dof=None) -> dict:
    out: dict[str, Any] = {c: np.nan for c in RESULT_COLUMNS}
    out["_deviance"] = np.nan
    out.update({"track_id": row.get("track_id"), "model": fm.family, "asymmetry_param": fm.a_name,
                "out_of_plane_param": fm.o_name, "verdict": "undecided", "evidence": "", "observables_used": ""})
    for c in PSI:
        out[c] = row.get(c, np.nan)
        out[c + "_se"] = row.get(c + "_se", np.nan)
    out["dT_rot_beats"] = row.get("dT_rot_beats", np.nan)
    obs_status = str(row.get("status", "ok"))
    use_rate = (use_dT_rot is True) or (use_dT_rot == "auto" and row.get("beat_frequency_source") == "meta")
    e3_only = row.get("orientation") == "e3"
    use_rate = use_rate and not e3_only  # e3 alone gives the roll per beat modulo one turn: maybe an alias
    names, y, C, notes = _measurement(row, use_rate, psi_floor, rate_floor, default_se, fm.interp_sd)
    names_ok = [n for n in names if n in fm.pred]
    if len(names_ok) < len(names):
        keep = [i for i, n in enumerate(names) if n in fm.pred]
        y, C, names = y[keep], C[np.ix_(keep, keep)], names_ok
    has_psi12 = any(n in names for n in ("psi1_deg", "psi2_deg"))
    if not any(n in PSI for n in names):  # dT_rot alone cannot place a point on the 2-d table
        reason = obs_status if obs_status != "ok" else "no psi could be estimated"
        out["lut_status"] = f"cannot decide: {reason}"
        return out
    out["observables_used"] = _used(names, xi1_sign)
    out["n_observables"] = len(names)
    chi2, best_reading = _chi2_surface(fm, names, y, C, xi1_sign)
    xa, prof_a = _refined_profile(fm, names, y, C, xi1_sign, chi2, axis=1, level=level)
    xo, prof_o = _refined_profile(fm, names, y, C, xi1_sign, chi2, axis=0, level=level)
    a_hat, a_lo, a_hi = _profile_interval(xa, prof_a, level)
    lo_hat, lo_lo, lo_hi = _profile_interval(xo, prof_o, level)
    cmin = float(min(prof_a.min(), prof_o.min()))
    out["_deviance"] = cmin + float(np.linalg.slogdet(C)[1])
    gof_chi2 = float(_refined_profile(fm, names, y, C, xi1_sign, best_reading, axis=1, which=1)[1].min())
    out.update(asymmetry=a_hat, asymmetry_lo=a_lo, asymmetry_hi=a_hi,
               out_of_plane=10**lo_hat, out_of_plane_lo=10**lo_lo, out_of_plane_hi=10**lo_hi, chi2_min=gof_chi2)
    dof = len(names) - 2
    out["gof_p"] = float(special.chdtrc(dof, gof_chi2)) if dof > 0 else np.nan
    lr = float(max(prof_a[0] - cmin, 0.0)) if fm.a[0] == 0 else np.nan
    t_dof = se_dof(row) if (lr_reference == "simulated" and lr_se_dof == "blocks") else None
    p = _boundary_tail(lr, t_dof) if np.isfinite(lr) else np.nan

    if lr_reference == "simulated" and np.isfinite(lr) and has_psi12 and p < SIMULATE_BELOW:
        p, _ = _null_p_value(fm, names, y, C, xi1_sign, chi2[0], lr,
                             rng if rng is not None else np.random.default_rng(0), n_null, dof=t_dof)
    out["lr_symmetric"], out["p_symmetric"] = lr, p
    margin = symmetric_margin if symmetric_margin is not None else 0.2 * (fm.a_range[1] - fm.a_range[0])
    status = []
    if not has_psi12:
        # psi3 (and dT_rot) bound the out-of-plane amplitude given any asymmetry; the asymmetry itself
        # would only be read off the prior, so it is not reported
        out.update(asymmetry=np.nan, asymmetry_lo=np.nan, asymmetry_hi=np.nan, lr_symmetric=np.nan,
                   p_symmetric=np.nan)
        lr = np.nan
        what = "only the head axis (e3) is tracked" if e3_only else "psi1/psi2 not estimable"
        status.append(f"cannot decide: {what}, so only psi3 is known; the asymmetry needs psi1/psi2, i.e. the "
                      "full head orientation (e1 or quaternions)")
        if e3_only:
            status.append("dT_rot not used: with e3 alone the roll per beat is known only modulo one turn (the "
                          "period may be an alias); the out-of-plane interval rests on psi3 alone")
    elif obs_status != "ok":
        status.append(f"observables: {obs_status}")
    if np.isfinite(out["gof_p"]) and out["gof_p"] < gof_threshold:
        status.append(f"off the table: no {fm.family} beat fits these observables "
                      f"(chi2 = {cmin:.3g}, p = {out['gof_p']:.1g})")
    if fm.n_failed:
        notes.append(f"{fm.n_failed} failed LUT points filled from neighbours")
    if a_hi >= fm.a[-1] - 1e-9:
        notes.append(f"{fm.a_name} at the table edge {fm.a[-1]:g}")
    decided = has_psi12 and not any(s.startswith("off the table") for s in status)
    if decided and np.isfinite(lr):
        if (p < alpha_test) if lr_reference == "simulated" else (lr > lr_crit):
            out["verdict"] = "asymmetric"
        elif a_hi <= margin:
            out["verdict"] = "symmetric"
    if np.isfinite(lr):
        verdict_txt = {"asymmetric": f"asymmetric: {fm.a_name} = 0 rejected",
                       "symmetric": f"symmetric: {fm.a_name} = 0 not rejected and {fm.a_name} < {margin:.3g}",
                       "undecided": f"undecided: data allow {fm.a_name} = 0 and {fm.a_name} up to {a_hi:.3g}"}
        txt = verdict_txt[out["verdict"]] if decided else "no verdict: this family does not fit the data"
        out["evidence"] = f"{txt} (2 dlnL = {lr:.3g}, p = {p:.2g})"
    if not status and out["verdict"] == "undecided" and decided:
        status.append(f"cannot decide: psi too uncertain to tell {fm.a_name} = 0 from {fm.a_name} = {a_hi:.2g}")
    out["lut_status"] = "; ".join(status + notes) if status else ("ok" if not notes else "ok; " + "; ".join(notes))
    return out


def summary_table(res: pd.DataFrame) -> pd.DataFrame:
    """Compact, human-readable view of :func:`infer` results (for the terminal).

    Columns: track, model (``*`` marks the best-fitting family), verdict, asymmetry and
    out-of-plane as "name=value [lo, hi]", p(sym), psi1/psi2/psi3 (deg), status.
    """
    def iv(name, v, lo, hi):
        return "" if not np.isfinite(v) else f"{name}={v:.2g} [{lo:.2g},{hi:.2g}]"

    rows = []
    psis = res[["psi1_deg", "psi2_deg", "psi3_deg"]].to_numpy(dtype=float)
    for r, psi in zip(res.itertuples(index=False), psis):
        rows.append({"track": r.track_id, "model": str(r.model) + ("*" if r.best_model else ""), "verdict": r.verdict,
                     "asymmetry": iv(r.asymmetry_param, r.asymmetry, r.asymmetry_lo, r.asymmetry_hi),
                     "out of plane": iv(r.out_of_plane_param, r.out_of_plane, r.out_of_plane_lo, r.out_of_plane_hi),
                     "p(sym)": r.p_symmetric,
                     "psi1/2/3 deg": "/".join("-" if not np.isfinite(v) else f"{v:.1f}" for v in psi),
                     "status": r.lut_status})
    return pd.DataFrame(rows)
