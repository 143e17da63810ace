"""Waveform-model fits to the body-frame centreline: the xyz-model and the kappa-model.

Both models are written for a flagellum of length L leaving the head junction along +xi3, with
zeta the axial distance (xyz) or s the arclength (kappa) from the junction and t the beat phase
(2 pi per beat):

* **xyz-model**: ``xi1 = A zeta [cos(k zeta - t) + B]``, ``xi2 = -alpha A zeta sin(k zeta - t)``
  (A: amplitude slope, k: wavenumber, B: one-sided shift, alpha: out-of-plane ratio);
* **kappa-model**: in-plane curvature ``kappa(s, t) = kappa0 + A_kappa cos(k s - t)`` with a
  constant torsion tau (kappa0: the static curvature, i.e. the asymmetry).

:func:`fit_xyz` fits the travelling wave to every frame's lateral displacement by linear least
squares (a shared k, the frame's own plane orientation and phase; see
:func:`spermtrack.beat.frame.body_frames`) and reports the medians over frames with intervals
from the spread between beats (that fit has no static-bend term, unlike the body frame's). :func:`fit_kappa` fits the kappa-model to the measured in-plane
curvature kymograph by non-linear least squares (``scipy.optimize.least_squares``) over all frames
and arc positions; its intervals come from the Jacobian, inflated by the number of arc samples
within the curvature filter (neighbouring curvatures are not independent). The torsion is the
curvature^2-weighted median of the measured torsion (torsion is undefined where the curvature
vanishes). Dimensionless values use ``length_um`` (default: the median traced arc beyond the junction).

Limits: B of the xyz-model is relative to the fitted head axis, which follows the proximal
flagellum; for a linear envelope a shift B tilts the mean shape rigidly, so most of it goes into
xi3 and the B reported is close to 0 -- the directly measured asymmetry is kappa0 (the mean
curvature), which no choice of axis changes.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from ..tracks import Tracks
from .analysis import CellState, _states, beat_analysis, wave_phase
from .frame import body_frames
from .shape import SMOOTH_UM

Z95 = 1.959963984540054


def _length(state: CellState, junction_um: float, length_um: float | None) -> float:
    """Flagellum length [um]: given, else the median over frames of the last traced arc beyond the junction."""
    if length_um:
        return float(length_um)
    seen = np.isfinite(state.lab).all(axis=2)
    last = np.array([state.arc[np.flatnonzero(r)[-1]] for r in seen if r.any()]) - state.arc[0]
    return float(np.median(last)) - junction_um if len(last) else float(state.arc[-1] - state.arc[0]) - junction_um


def _beat_groups(state: CellState) -> np.ndarray:
    ph = wave_phase(state)
    if not np.isfinite(ph).all():
        return np.zeros(len(state.t), int)
    ph = ph if ph[-1] >= ph[0] else -ph
    return np.floor((ph - ph[0]) / (2 * np.pi)).astype(int)


def _spread(values: np.ndarray, groups: np.ndarray) -> float:
    """Standard error of the median from the spread of per-beat medians."""
    ok = np.isfinite(values)
    meds = [np.median(values[ok & (groups == g)]) for g in np.unique(groups[ok])
            if (ok & (groups == g)).sum() >= 3]
    return float(np.std(meds, ddof=1) / np.sqrt(len(meds))) if len(meds) >= 2 else np.nan


def _xyz_row(state: CellState, junction_um: float, length_um: float | None, **windows) -> dict:
    fr = body_frames(state.arc, state.lab, junction_um=junction_um, static_bend=False, axis_fit=state.axis_fit,
                     **windows)
    L = _length(state, junction_um, length_um)
    groups = _beat_groups(state)
    A, alpha = np.asarray(fr["amplitude"]), np.asarray(fr["out_of_plane"])
    with np.errstate(invalid="ignore", divide="ignore"):
        B = fr["offset"] / A
        resid = np.sqrt(fr["rss"] / np.maximum(fr["n_points"], 1))
    k = fr["wavenumber_per_um"]
    row: dict[str, Any] = {"track_id": state.track_id, "model": "xyz", "length_um": L}
    for name, v in (("A", A), ("alpha", alpha), ("B", B)):
        row[name] = float(np.nanmedian(v)) if np.isfinite(v).any() else np.nan
        se = _spread(v, groups)
        row[f"{name}_lo"], row[f"{name}_hi"] = row[name] - Z95 * se, row[name] + Z95 * se
    row["k_per_um"] = k
    row["k"] = k * L
    row["residual_um"] = float(np.nanmedian(resid)) if np.isfinite(resid).any() else np.nan
    row["n_frames"] = int(np.isfinite(A).sum())
    return row


def fit_xyz(tracks: Tracks, *, fps: float | None = None, junction_um: float = 2.0,
            length_um: float | None = None, **kw) -> pd.DataFrame:
    """xyz-model per cell: ``A, alpha, B`` (dimensionless) with 95 % intervals ``_lo/_hi`` (spread
    between beats), ``k_per_um`` [rad/um] and ``k`` [rad per flagellum length ``length_um``],
    ``residual_um`` (median RMS distance of the points from the fitted wave), ``n_frames``."""
    windows = {k: v for k, v in kw.items() if k in ("axis_window_um", "plane_window_um")}
    return pd.DataFrame([_xyz_row(st, junction_um, length_um, **windows)
                         for _, st in _states(tracks, fps=fps, junction_um=junction_um, **kw)])


def _kappa_row(state: CellState, beat_hz: float, junction_um: float, length_um: float | None,
               smooth_um: float) -> dict:
    L = _length(state, junction_um, length_um)
    s = state.arc - state.arc[0]
    cols = np.flatnonzero((s >= junction_um + 2.5) & (s <= s.max() - smooth_um))
    kap = state.shape["curvature"][:, cols]
    ss = np.broadcast_to(s[cols] - junction_um, kap.shape)
    tt = np.broadcast_to(state.t[:, None], kap.shape)
    ok = np.isfinite(kap)
    y, sv, tv = kap[ok], ss[ok], tt[ok]
    row: dict[str, Any] = {"track_id": state.track_id, "model": "kappa", "length_um": L}
    if len(y) < 20 or not np.isfinite(beat_hz):
        return row
    k0 = state.frames["wavenumber_per_um"]
    w0 = 2 * np.pi * beat_hz

    def design(k, w):
        ph = k * sv - w * tv
        return np.column_stack([np.ones_like(ph), np.cos(ph), np.sin(ph)])

    c, *_ = np.linalg.lstsq(design(k0, w0), y, rcond=None)
    x0 = [c[0], np.hypot(c[1], c[2]), k0, w0, np.arctan2(c[2], c[1])]

    def model(p):
        return p[0] + p[1] * np.cos(p[2] * sv - p[3] * tv - p[4])

    res = least_squares(lambda p: model(p) - y, x0, x_scale="jac")
    p = res.x.copy()
    if p[1] < 0:
        p[1], p[4] = -p[1], p[4] + np.pi
    dof = max(len(y) - len(p), 1)
    s2 = 2 * res.cost / dof
    ds = float(np.median(np.diff(state.arc)))
    inflate = max(1.0, smooth_um / ds)
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac) * s2 * inflate
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        se = np.full(len(p), np.nan)
    tors = state.shape["torsion"][:, cols]
    wt = state.shape["curvature_3d"][:, cols] ** 2
    okt = np.isfinite(tors) & np.isfinite(wt)
    tau = np.nan
    if okt.sum() > 10:
        order = np.argsort(tors[okt])
        cw = np.cumsum(wt[okt][order])
        tau = float(tors[okt][order][np.searchsorted(cw, cw[-1] / 2)])
    for name, v, e, scale in (("kappa0", p[0], se[0], L), ("A_kappa", p[1], se[1], L), ("k", p[2], se[2], L)):
        row[name] = v * scale
        row[f"{name}_lo"], row[f"{name}_hi"] = (v - Z95 * e) * scale, (v + Z95 * e) * scale
    row.update({"kappa0_per_um": p[0], "A_kappa_per_um": p[1], "k_per_um": p[2], "tau": tau * L if np.isfinite(tau)
                else np.nan, "tau_per_um": tau, "beat_frequency_hz": p[3] / (2 * np.pi),
                "residual_per_um": float(np.sqrt(s2)), "n_points": int(len(y))})
    return row


def fit_kappa(tracks: Tracks, *, fps: float | None = None, junction_um: float = 2.0,
              length_um: float | None = None, smooth_um: float = SMOOTH_UM, band_hz=None, **kw) -> pd.DataFrame:
    """kappa-model per cell: ``kappa0, A_kappa, k`` (per flagellum length ``length_um``) with 95 %
    intervals ``_lo/_hi``, the same per um (``*_per_um``), ``tau`` / ``tau_per_um`` (torsion,
    no interval), the fitted ``beat_frequency_hz``, ``residual_per_um`` (RMS curvature residual)
    and ``n_points``."""
    cells = beat_analysis(tracks, band_hz=band_hz, fps=fps, junction_um=junction_um, **kw).set_index("track_id")
    rows = []
    for tid, st in _states(tracks, fps=fps, junction_um=junction_um, **kw):
        f = cells.loc[tid, "beat_frequency_hz"] if tid in cells.index else np.nan
        rows.append(_kappa_row(st, float(f), junction_um, length_um, smooth_um))
    return pd.DataFrame(rows)


def measured_asymmetry(tracks: Tracks, **kw) -> pd.DataFrame:
    """The asymmetry measured directly on the centreline, per track, for comparison with the one
    inferred from the head's psi (``spermtrack infer-asymmetry``).

    Columns ``track_id``, ``measured_kappa0`` with ``measured_kappa0_lo/_hi`` (kappa-model static
    curvature per flagellum length, 95 %), ``measured_tau`` (per length), ``measured_B`` with
    ``_lo/_hi`` and ``measured_alpha`` with ``_lo/_hi`` (xyz-model; B relative to the proximal
    axis, see the module notes), ``measured_length_um``. Empty when there is no centreline.
    """
    if tracks.centreline is None or tracks.centreline.empty:
        return pd.DataFrame(columns=["track_id"])
    length = kw.pop("length_um", None) or tracks.meta.get("flagellum_length_um")
    k = fit_kappa(tracks, length_um=length, **kw)
    x = fit_xyz(tracks, length_um=length, **{a: b for a, b in kw.items() if a != "band_hz"})
    out = k[["track_id", "length_um", "kappa0", "kappa0_lo", "kappa0_hi", "tau"]].merge(
        x[["track_id", "B", "B_lo", "B_hi", "alpha", "alpha_lo", "alpha_hi"]], on="track_id", how="outer")
    return out.rename(columns=lambda c: c if c == "track_id" else f"measured_{c}")
