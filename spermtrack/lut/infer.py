"""Waveform-asymmetry inference from measured head-orientation observables (tilt angles psi, rotation period).

Model
-----
For one model family (xyz-model at one k, or kappa-model) the table gives the
observables m(a, o) on a grid of asymmetry a (B or kappa0) and out-of-plane amplitude
o (alpha or tau). Each observable is interpolated by a bicubic spline in
(a, log10 o) -- smooth, and log-spaced like the table. The measured observables y
(psi1, psi2, psi3 in degrees, optionally the head-rotation rate 1/dT_rot in
rotations per beat) have the covariance C estimated by `spermtrack.observables`
(bootstrap over rotation periods), to which a model-error floor is added
(interpolation, discretisation and the idealised waveform are not exact). The
likelihood is Gaussian, chi2(a, o) = (y - m)^T C^-1 (y - m), evaluated on a fine
grid over the whole table.

Sign of xi1. Lab data rarely know which way +xi1 points; flipping it flips xi2 as
well and maps (psi1, psi2) to (180 - psi1, 180 - psi2), which is also how a mirror
(negative) asymmetry looks. With ``xi1_sign="unknown"`` (default) the likelihood is
the equal mixture of the two readings: it depends on psi1 only through |psi1 - 90|
(and on the relative sign of psi1 - 90 and psi2 - 90, which a flip keeps).

Intervals are profile-likelihood intervals: {a : min_o chi2(a, o) - chi2_min <= q},
q the chi2(1) quantile of ``ci`` (2.71 for 90 %). Profiling rather than
marginalising keeps the interval independent of an arbitrary prior over the
log-spaced out-of-plane range, over much of which (alpha -> 0) psi hardly changes,
so a marginal interval would be decided by the prior rather than the data.

Verdict. The evidence against a symmetric beat is the likelihood-ratio statistic
LR = min_o chi2(0, o) - chi2_min. a = 0 is on the boundary of the parameter space,
so under a symmetric beat LR follows the mixture 1/2 chi2(0) + 1/2 chi2(1)
(Chernoff 1954), p = 1/2 P(chi2_1 > LR). "asymmetric" when p < ``alpha_test``
(default 0.01, LR > 5.41); "symmetric" when not, and the upper end of the interval
is below ``symmetric_margin`` (default 20 % of the table's asymmetry range: B 0.1,
kappa0 0.12); otherwise "undecided" (the data allow both a symmetric beat and a
relevant asymmetry).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import special, stats
from scipy.interpolate import NearestNDInterpolator, RectBivariateSpline

from .._isolation import failure_status, map_isolated
from .store import LUT, load

PSI = ["psi1_deg", "psi2_deg", "psi3_deg"]
RESULT_COLUMNS = [
    "track_id", "model", "lut_status", "asymmetry_param", "asymmetry", "asymmetry_lo", "asymmetry_hi",
    "out_of_plane_param", "out_of_plane", "out_of_plane_lo", "out_of_plane_hi", "verdict", "evidence",
    "lr_symmetric", "p_symmetric", "chi2_min", "n_observables", "gof_p", "best_model",
    "psi1_deg", "psi1_deg_se", "psi2_deg", "psi2_deg_se", "psi3_deg", "psi3_deg_se", "dT_rot_beats",
    "observables_used",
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
        pred = {}
        for name, v in columns.items():
            good = ok & np.isfinite(v)
            if not good.any():
                continue
            if not good.all():  # failed points: fill from the nearest computed neighbour
                v = np.where(good, v, NearestNDInterpolator(pts[good], v[good])(pts))
            spl = RectBivariateSpline(g.asymmetry, lo, v.reshape(na, no), kx=min(3, na - 1), ky=min(3, no - 1))
            pred[name] = spl(fa, fo)
        return cls(family, g.asymmetry_name, g.out_of_plane_name, fa, fo, pred, int((~ok).sum()),
                   (float(g.asymmetry[0]), float(g.asymmetry[-1])))


def _profile_interval(x: np.ndarray, prof: np.ndarray, level: float) -> tuple[float, float, float]:
    """ML estimate (parabolic refinement) and the profile interval {prof - min <= level} on axis x."""
    k = int(np.argmin(prof))
    best = x[k]
    if 0 < k < len(x) - 1:
        f0, f1, f2 = prof[k - 1], prof[k], prof[k + 1]
        den = f0 - 2 * f1 + f2
        if den > 0:
            best = x[k] + float(np.clip(0.5 * (f0 - f2) / den, -0.5, 0.5)) * (x[1] - x[0])
    rel = prof - prof[k]
    inside = np.flatnonzero(rel <= level)
    i, j = inside[0], inside[-1]

    def cross(i_out, i_in):
        r0, r1 = rel[i_out] - level, rel[i_in] - level
        return x[i_in] + (x[i_out] - x[i_in]) * (r1 / (r1 - r0)) if r1 != r0 else x[i_in]

    lo = x[0] if i == 0 else cross(i - 1, i)
    hi = x[-1] if j == len(x) - 1 else cross(j + 1, j)
    return float(best), float(lo), float(hi)


def _measurement(row, use_rate: bool, psi_floor: float, rate_rel_floor: float, default_psi_se: float):
    """Observed vector, covariance, names and notes for one track."""
    names, y, var, notes = [], [], [], []
    for c in PSI:
        v = float(row.get(c, np.nan))
        if np.isfinite(v):
            se = float(row.get(c + "_se", np.nan))
            if not np.isfinite(se):
                se = default_psi_se
                notes.append(f"{c[:4]} uncertainty unknown, assumed {default_psi_se:g} deg")
            names.append(c)
            y.append(v)
            var.append(se**2 + psi_floor**2)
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
            C[-1, -1] = (dT_se / dT**2) ** 2 + (rate_rel_floor * rate) ** 2
    if len(names) > 1:  # keep the covariance positive definite (bootstrap covariances may not be)
        w, V = np.linalg.eigh(C)
        C = (V * np.maximum(w, 1e-6 * w.max())) @ V.T
    return names, np.asarray(y, float), C, notes


def _chi2_surface(fm: FamilyModel, names, y, C, xi1_sign: str) -> np.ndarray:
    P = fm.stacked(tuple(names))                               # (G, m) predictions on the fine grid
    shape = (fm.a.size, fm.log_o.size)
    Winv = np.linalg.inv(np.linalg.cholesky(C)).T              # whitening: z = (y - m) @ Winv

    def chi2(yv, W):
        z = (yv - P) @ W
        return np.einsum("gi,gi->g", z, z).reshape(shape)

    c = chi2(y, Winv)
    if xi1_sign == "unknown" and "psi1_deg" in names:
        J = np.array([-1.0 if n in ("psi1_deg", "psi2_deg") else 1.0 for n in names])
        yf = np.where(J < 0, 180.0 - y, y)
        cf = chi2(yf, np.linalg.inv(np.linalg.cholesky(C * np.outer(J, J))).T)
        m = np.minimum(c, cf)
        # equal-weight mixture of the two readings, normalised so a perfect fit of one gives ~0
        c = m - 2.0 * np.log(0.5 * (np.exp(-(c - m) / 2) + np.exp(-(cf - m) / 2))) - 2.0 * np.log(2.0)
        c = np.maximum(c, 0.0)
    return c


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
          xi1_sign: str = "unknown", use_dT_rot: str | bool = "auto", model_sigma_deg: float = 0.25,
          dT_rot_rel_sigma: float = 0.1, default_psi_se_deg: float = 3.0, alpha_test: float = 0.01,
          symmetric_margin: float | None = None, gof_threshold: float = 1e-3,
          n_fine: tuple[int, int] = (81, 97)) -> pd.DataFrame:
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
        an estimate built on an estimate.
    model_sigma_deg : float
        Model-error floor added (in quadrature) to each psi uncertainty, deg (0.25: the size of
        the biases of the psi estimators on simulated tracks, so intervals are not over-confident).
    dT_rot_rel_sigma : float
        Relative model-error floor on the rotation rate.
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

    Returns
    -------
    pandas.DataFrame
        One row per track per family, columns :data:`RESULT_COLUMNS`: ``asymmetry`` (B, or kappa0
        in 1/L) and ``out_of_plane`` (alpha, or tau in 1/L), each with ``_lo/_hi`` (profile
        interval at ``ci``), ``verdict`` ("symmetric" | "asymmetric" | "undecided"), ``evidence``
        (plain text), ``lr_symmetric`` / ``p_symmetric`` (test of asymmetry = 0), ``chi2_min``,
        ``gof_p``, ``best_model`` (family that fits this track best), the psi used (deg) and
        ``observables_used``. ``lut_status`` is "ok" or a plain-language reason.
    """
    if xi1_sign not in ("unknown", "known"):
        raise ValueError("xi1_sign must be 'unknown' or 'known'")
    if not isinstance(lut, LUT):
        lut = load(lut)
    families = select_families(lut, models)
    fms = {f: FamilyModel.from_lut(lut, f, n_fine) for f in families}
    level = float(stats.chi2.ppf(ci, 1))
    lr_crit = float(stats.chi2.isf(2 * alpha_test, 1))
    rows = []
    for row in observables.to_dict(orient="records"):
        track_rows = []
        for fm in fms.values():
            track_rows += map_isolated(  # one failing (track, family) fit is that row's lut_status
                lambda fm: _infer_one(row, fm, xi1_sign, use_dT_rot, model_sigma_deg, dT_rot_rel_sigma,
                                      default_psi_se_deg, level, lr_crit, symmetric_margin, gof_threshold),
                [fm], lambda fm, exc: {**dict.fromkeys(RESULT_COLUMNS, np.nan), "track_id": row.get("track_id"),
                                       "model": fm.family, "lut_status": failure_status(exc), "verdict": "undecided"})
        chis = np.array([r["chi2_min"] for r in track_rows], float)
        best = int(np.nanargmin(chis)) if np.isfinite(chis).any() else -1
        for i, r in enumerate(track_rows):
            r["best_model"] = i == best
        rows.extend(track_rows)
    out = pd.DataFrame(rows, columns=RESULT_COLUMNS)
    out.attrs["units"] = {"asymmetry": "B: -, kappa0: 1/L", "out_of_plane": "alpha: -, tau: 1/L",
                          "psi1_deg": "deg", "psi2_deg": "deg", "psi3_deg": "deg", "dT_rot_beats": "beat"}
    out.attrs["lut"] = {"path": str(lut.path) if lut.path else None, "content_hash": lut.meta.get("content_hash"),
                        "ci": ci, "alpha_test": alpha_test}
    return out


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
               symmetric_margin, gof_threshold) -> dict:
    out: dict[str, Any] = {c: np.nan for c in RESULT_COLUMNS}
    out.update({"track_id": row.get("track_id"), "model": fm.family, "asymmetry_param": fm.a_name,
                "out_of_plane_param": fm.o_name, "verdict": "undecided", "evidence": "", "observables_used": ""})
    for c in PSI:
        out[c] = row.get(c, np.nan)
        out[c + "_se"] = row.get(c + "_se", np.nan)
    out["dT_rot_beats"] = row.get("dT_rot_beats", np.nan)
    obs_status = str(row.get("status", "ok"))
    use_rate = (use_dT_rot is True) or (use_dT_rot == "auto" and row.get("beat_frequency_source") == "meta")
    names, y, C, notes = _measurement(row, use_rate, psi_floor, rate_floor, default_se)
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
    chi2 = _chi2_surface(fm, names, y, C, xi1_sign)
    prof_a = chi2.min(axis=1)
    prof_o = chi2.min(axis=0)
    a_hat, a_lo, a_hi = _profile_interval(fm.a, prof_a, level)
    lo_hat, lo_lo, lo_hi = _profile_interval(fm.log_o, prof_o, level)
    cmin = float(chi2.min())
    out.update(asymmetry=a_hat, asymmetry_lo=a_lo, asymmetry_hi=a_hi,
               out_of_plane=10**lo_hat, out_of_plane_lo=10**lo_lo, out_of_plane_hi=10**lo_hi, chi2_min=cmin)
    dof = len(names) - 2
    out["gof_p"] = float(special.chdtrc(dof, cmin)) if dof > 0 else np.nan
    lr = float(prof_a[0] - cmin) if fm.a[0] == 0 else np.nan
    p = float(0.5 * special.chdtrc(1, lr)) if lr > 0 else 1.0 if np.isfinite(lr) else np.nan
    out["lr_symmetric"], out["p_symmetric"] = lr, p
    margin = symmetric_margin if symmetric_margin is not None else 0.2 * (fm.a_range[1] - fm.a_range[0])
    status = []
    if not has_psi12:
        # psi3 (and dT_rot) bound the out-of-plane amplitude given any asymmetry; the asymmetry itself
        # would only be read off the prior, so it is not reported
        out.update(asymmetry=np.nan, asymmetry_lo=np.nan, asymmetry_hi=np.nan, lr_symmetric=np.nan,
                   p_symmetric=np.nan)
        lr = np.nan
        what = "only the head axis (e3) is tracked" if row.get("orientation") == "e3" else "psi1/psi2 not estimable"
        status.append(f"cannot decide: {what}, so only psi3 is known; the asymmetry needs psi1/psi2, i.e. the "
                      "full head orientation (e1 or quaternions)")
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
        if lr > lr_crit:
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
