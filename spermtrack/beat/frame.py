"""The cell's body frame per frame, from a flagellum centreline.

Input is a centreline ``c`` of shape ``(F, P, 3)`` (frames x arc positions x xyz, um, NaN =
missing point) sampled at arc positions ``arc`` (P,) um, arc 0 = the head centre (SpermQ-MF's
first trace point). Per frame:

* head: the arc-0 point;
* xi3, first estimate: the least-squares slope dc/ds over a proximal arc window (default
  2.5-10 um). The first microns are skipped: in a multifocal reconstruction they have the worst
  z precision. xi3 points from the head towards the flagellum. A frame whose points span less
  than two thirds of the window (e.g. its proximal points are missing) has no xi3;
* xi3, the head axis (``axis_fit``): the proximal slope swings with the beat relative to the
  rigid head (by 8-13 deg on simulated human cells), which biases every angle measured from
  it (psi3 by up to +12 deg). The data hold no head, so the head axis follows from how the
  flagellum is attached to it. The travelling-wave fit below has a rigid-tilt term
  ``zeta a0``; relative to a tilted axis, ``a0`` changes by exactly the tilt. ``"tilt"``: the
  head axis is the one about which ``a0`` does not swing with the beat (``a0`` constant: the
  mean over the beat phase of the first estimate's ``a0``, robust to outlier frames; a wave whose amplitude grows from the junction, the xyz-model); ``"clamped"``: the
  flagellum leaves the head along a fixed direction, so the head axis is the junction tangent
  (a parabola's tangent at ``junction_um`` over the xi3 window), and ``a0`` minus that
  tangent, a function of the beat phase only, is fitted on three harmonics of the wave phase
  over all frames (robustly: outlier frames left out), so the tangent's noise averages out over
  the beats. In both, each frame's axis is moved by its own ``a0`` less the target, then the
  wave (and its wavenumber) is fitted again, until no frame moves by more than 2e-4 rad (at
  most 8 steps); a frame that would move by more than 0.5 rad keeps its axis (a faulty trace).
  Because ``a0`` comes from the whole flagellum, the per-frame noise of the proximal slope
  cancels too. ``"auto"`` (default) chooses ``"clamped"`` when a wave of constant amplitude
  explains the lateral displacement better than a linearly growing one (the kappa-model's
  shape), else ``"tilt"``. ``"slope"`` keeps the first estimate; ``"tangent"`` takes the
  parabola's tangent per frame (noisy). The constant part of the head-flagellum angle is not
  in the data (it cannot be told from the static bend B of the xyz-model);
* xi1: the beat plane of that frame alone, so it follows the plane however fast the cell rolls.
  The lateral displacement w (perpendicular to xi3, relative to the head point, as a complex
  number in a reference basis of that plane) of the points in the beat-plane window (default
  2.5-45 um) is fitted by a travelling wave with a linear envelope,
  ``w = zeta (a0 + ap exp(i k zeta) + am exp(-i k zeta) + a1 zeta)`` (zeta = axial distance from
  the junction; a1 takes up a static bend), linear least squares per frame; a wave ``A [cos(k zeta - t) xi1 - alpha sin(k zeta - t) xi2]``
  has ``arg ap + arg am = 2 angle(xi1)``, so xi1 is found from a single frame even for a
  three-dimensional beat (a principal-axis fit of a partial wavelength is not: it turns with the
  wave). The wavenumber k is the one that best explains all frames. The sign of xi1 is continuous
  from frame to frame (against an amplitude-weighted memory of the last frames) and the whole track is flipped so that the
  flagellum bends towards +xi1 on average (mean curvature >= 0, the side of the static
  curvature; a convention: a beat without static curvature has no preferred side);
* out_of_plane: (|am| - |ap|) / (|am| + |ap|) turned into the ratio alpha of the minor to the major
  amplitude of the wave (0 = planar; near 1 the beat plane is undefined).

With ``axis_fit="slope"`` the estimated frame moves with the beat relative to the rigid head
(xi3 is the proximal slope, which bends with the flagellum), but it is a function of the
body-frame shape only, so it is beat-periodic for a steady swimmer; :mod:`spermtrack.beat.roll`
uses that (and is unchanged by the other choices).
"""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

#: Default arc window [um] of the xi3 fit and of the beat-plane (xi1) estimate.
AXIS_WINDOW_UM = (2.5, 10.0)
PLANE_WINDOW_UM = (2.5, 45.0)
#: Fraction of the xi3 window that the points of a frame must span.
AXIS_COVERAGE = 2.0 / 3.0
#: Ways of finding xi3 (:func:`body_frames` ``axis_fit``) and the default.
AXIS_FITS = ("auto", "tilt", "clamped", "slope", "tangent")
DEFAULT_AXIS_FIT = "auto"
#: Harmonics of the beat phase in the head-frame regression, and refinement steps of xi3.
HEAD_HARMONICS = 3
REFINE_STEPS = 8
#: Largest xi3 correction of one frame in one step [rad]; robust fits leave out residuals beyond
#: this many robust standard deviations.
MAX_STEP_RAD = 0.5
OUTLIER_MADS = 5.0
#: Refinement stops when no frame's xi3 moves more than this [rad].
REFINE_TOL_RAD = 2e-4


def centreline_array(centreline: pd.DataFrame, track_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One track's long-form centreline (``track_id, t, s, x, y, z``) -> ``(t (F,), arc (P,), c (F, P, 3))``.

    Frames are the distinct ``t`` of the track, arc positions the distinct ``s`` (rounded to
    1e-6 um); absent points are NaN.
    """
    cl = centreline[centreline["track_id"].astype(str) == str(track_id)]
    if cl.empty:
        raise ValueError(f"track {track_id}: no centreline points")
    t, ti = np.unique(cl["t"].to_numpy(float), return_inverse=True)
    arc, si = np.unique(np.round(cl["s"].to_numpy(float), 6), return_inverse=True)
    c = np.full((len(t), len(arc), 3), np.nan)
    c[ti, si] = cl[["x", "y", "z"]].to_numpy(float)
    return t, arc, c


def axis_slope(s: np.ndarray, c: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Least-squares slope dc/ds per frame over the points ``use`` (F, P) bool; ``c`` (F, P, 3).

    Returns (F, 3); NaN where fewer than 3 points are used.
    """
    w = use.astype(float)
    sw = w.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        sbar = (w * s).sum(axis=1, keepdims=True) / sw
        cz = np.where(use[..., None], c, 0.0)
        cbar = (w[..., None] * cz).sum(axis=1, keepdims=True) / sw[..., None]
        ds = (s - sbar) * w
        num = (ds[..., None] * (cz - cbar)).sum(axis=1)
        den = (ds * (s - sbar)).sum(axis=1, keepdims=True)
        out = num / den
    out[use.sum(axis=1) < 3] = np.nan
    return out


def _plane_basis(e3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A reference basis (u, v) of the plane perpendicular to each e3, continuous in time."""
    mean = np.nanmean(e3, axis=0) if np.isfinite(e3).any() else np.array([0.0, 0.0, 1.0])
    ref = np.eye(3)[int(np.argmin(np.abs(mean)))]
    u = ref - np.einsum("fk,k->f", e3, ref)[:, None] * e3
    with np.errstate(invalid="ignore", divide="ignore"):
        u = u / np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(e3, u)


def wave_coefficients(w: np.ndarray, zeta: np.ndarray, use: np.ndarray, k: float, static_bend: bool = True
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame least squares of the complex lateral displacement ``w`` (F, P) on a travelling wave.

    Model ``w = zeta * (a0 + ap exp(i k zeta) + am exp(-i k zeta) + a1 zeta / 100)`` over the
    points ``use`` (a1: a static bend, scaled by 100 um to keep the system well conditioned; left
    out when ``static_bend`` is False); returns the coefficients (F, 3 or 4) complex (a0, ap, am[, a1])
    and the residual sum of squares (F,).
    """
    z = np.where(use, zeta, 0.0)
    cols = [np.ones_like(z), np.exp(1j * k * z), np.exp(-1j * k * z)] + ([z / 100.0] if static_bend else [])
    X = z[..., None] * np.stack(cols, axis=-1)
    X = np.where(use[..., None], X, 0.0)
    wu = np.where(use, w, 0.0)
    XtX = np.einsum("fpi,fpj->fij", X.conj(), X) + 1e-9 * np.eye(len(cols))
    Xtw = np.einsum("fpi,fp->fi", X.conj(), wu)
    a = np.linalg.solve(XtX, Xtw[..., None])[..., 0]
    resid = wu - np.einsum("fpi,fi->fp", X, a)
    return a, (np.abs(resid) ** 2).sum(axis=1)


def axis_tangent(s: np.ndarray, c: np.ndarray, use: np.ndarray, at: float) -> np.ndarray:
    """Tangent dc/ds at arc ``at`` of a per-frame least-squares parabola through the points ``use``.

    ``s`` (1, P) or (F, P), ``c`` (F, P, 3), ``use`` (F, P) bool; (F, 3), NaN with fewer than 4 points.
    """
    u = np.where(use, np.broadcast_to(s, use.shape) - at, 0.0)
    X = np.stack([np.ones_like(u), u, u * u], axis=-1) * use[..., None]
    XtX = np.einsum("fpi,fpj->fij", X, X) + 1e-12 * np.eye(3)
    Xtc = np.einsum("fpi,fpk->fik", X, np.where(use[..., None], c, 0.0))
    out = np.linalg.solve(XtX, Xtc)[:, 1, :]
    out[use.sum(axis=1) < 4] = np.nan
    return out


def phase_regression(y: np.ndarray, phase: np.ndarray, harmonics: int = HEAD_HARMONICS,
                     constant: bool = False) -> np.ndarray:
    """Robust least-squares fit of ``y`` (F,) on a Fourier series of the beat phase, evaluated per frame.

    ``phase`` (F,) [rad]; basis ``1, cos(m phase), sin(m phase)`` for m = 1 .. ``harmonics``
    (``harmonics=0``: a robust mean); ``constant``: return only the constant term (the mean over
    the beat phase) for every frame. Frames whose residual exceeds ``OUTLIER_MADS`` robust standard
    deviations are left out and the fit repeated (twice), so that a faulty frame (a trace that
    starts mid-flagellum, a mis-localised head) does not move the others. Frames with a NaN
    ``phase`` get the constant term, frames with a NaN ``y`` the fitted value. With fewer than
    four usable frames per basis function the fit is the median; NaN when nothing is usable.
    """
    y = np.asarray(y)
    good = np.isfinite(y)
    med = (np.median(y[good].real) + 1j * np.median(y[good].imag) if np.iscomplexobj(y) else np.median(y[good])) \
        if good.any() else np.nan
    ok = good & np.isfinite(phase)
    X = np.column_stack([np.ones(len(y))] + [f(m * np.nan_to_num(phase)) for m in range(1, harmonics + 1)
                                              for f in (np.cos, np.sin)])
    if ok.sum() < 4 * X.shape[1]:
        return np.full(len(y), med, dtype=y.dtype)
    use = ok.copy()
    for _ in range(3):
        coef = np.linalg.lstsq(X[use], y[use], rcond=None)[0]
        r = np.abs(y - X @ coef)
        scale = 1.4826 * np.median(r[use])
        keep = ok & (r <= OUTLIER_MADS * scale) if scale > 0 else use
        if keep.sum() < 4 * X.shape[1] or (keep == use).all():
            break
        use = keep
    if constant:
        return np.full(len(y), coef[0], dtype=np.result_type(y, coef))
    out = X @ coef
    out[~np.isfinite(phase)] = coef[0]
    return out


def _axis_points(s: np.ndarray, valid: np.ndarray, axis_window_um: tuple[float, float]) -> np.ndarray:
    """Points (F, P) of the xi3 window; a frame whose points span less than ``AXIS_COVERAGE`` of it has none."""
    lo3, hi3 = axis_window_um
    in3 = valid & ((s >= lo3 - 1e-9) & (s <= hi3 + 1e-9))[None, :]
    # the points must cover most of the window: an axis fitted on one end of it only (e.g. the
    # proximal points missing) is a different, biased axis -- that frame has none (NaN)
    s_in = np.where(in3, s[None, :], np.nan)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        span = np.nanmax(s_in, axis=1) - np.nanmin(s_in, axis=1)
    return in3 & (np.nan_to_num(span) >= AXIS_COVERAGE * (min(hi3, float(s.max())) - lo3))[:, None]


def _trimmed_sum(r: np.ndarray, keep: float = 0.9) -> float:
    """Sum of the smallest ``keep`` share of ``r`` (at least one value)."""
    r = np.sort(np.asarray(r, float))
    return float(r[:max(1, int(np.ceil(keep * len(r))))].sum())


def _wavenumber(w: np.ndarray, zeta: np.ndarray, use: np.ndarray, static_bend: bool,
                near: float | None = None) -> float:
    """The wavenumber [rad/um] whose travelling wave best explains the frames (scan, then parabola);
    ``near``: scan only within 15 % of this value (a refinement)."""
    span = max(float(np.nanmax(np.where(use, zeta, np.nan))) if use.any() else 1.0, 1.0)
    grid = (2 * np.pi / span * np.linspace(0.3, 3.0, 55) if near is None or not np.isfinite(near)
            else near * np.linspace(0.85, 1.15, 11))
    sub = slice(None, None, max(1, len(w) // 100))  # 100 frames are plenty to place k
    # the best 90 % of the frames: a faulty trace (one that starts down the flagellum) cannot move k
    rss = np.array([_trimmed_sum(wave_coefficients(w[sub], zeta[sub], use[sub], k, static_bend)[1]) for k in grid])
    i = int(np.argmin(rss))
    k = float(grid[i])
    if 0 < i < len(grid) - 1:
        a_, b_, c_ = rss[i - 1: i + 2]
        den = a_ - 2 * b_ + c_
        if den > 0:
            k += 0.5 * (a_ - c_) / den * float(grid[1] - grid[0])
    return k


def _envelope_rss(w: np.ndarray, zeta: np.ndarray, use: np.ndarray, envelope: str) -> float:
    """Least residual sum of squares [um^2] over a wavenumber scan of a travelling wave whose
    amplitude grows linearly from the junction (``"linear"``) or is constant (``"constant"``),
    each with an offset, a rigid tilt and a static bend per frame (100 frames at most)."""
    sub = slice(None, None, max(1, len(w) // 100))
    w, zeta, use = w[sub], zeta[sub], use[sub]
    if not use.any():
        return float("nan")
    z = np.where(use, zeta, 0.0)
    span = max(float(z.max()), 1.0)
    wu = np.where(use, w, 0.0)
    best = np.inf
    for k in 2 * np.pi / span * np.linspace(0.3, 3.0, 55):
        wave = [np.exp(1j * k * z), np.exp(-1j * k * z)]
        env = z if envelope == "linear" else np.ones_like(z)
        X = np.stack([np.ones_like(z), z, z * z / 100, env * wave[0], env * wave[1]], axis=-1)
        X = np.where(use[..., None], X, 0.0)
        XtX = np.einsum("fpi,fpj->fij", X.conj(), X) + 1e-9 * np.eye(X.shape[-1])
        a = np.linalg.solve(XtX, np.einsum("fpi,fp->fi", X.conj(), wu)[..., None])[..., 0]
        best = min(best, float((np.abs(wu - np.einsum("fpi,fi->fp", X, a)) ** 2).sum()))
    return best


def _envelope_ratio(fr: dict) -> float:
    """RSS of a constant-amplitude wave over that of a linearly growing one (< 1: a kappa-like,
    clamped beat; > 1: an xyz-like beat; NaN when no frame has a wave fit)."""
    lin = _envelope_rss(fr["_w"], fr["_zeta"], fr["_use"], "linear")
    const = _envelope_rss(fr["_w"], fr["_zeta"], fr["_use"], "constant")
    return const / lin if lin > 0 else float("nan")


def _frame_on_axis(s: np.ndarray, c: np.ndarray, valid: np.ndarray, head: np.ndarray, e3: np.ndarray,
                   plane_window_um: tuple[float, float], junction_um: float, k: float | None,
                   static_bend: bool, k_near: float | None = None) -> dict[str, Any]:
    """Beat plane (xi1), wave phase, amplitude, offset and the wave coefficients, given xi3 (F, 3)."""
    lo1, hi1 = plane_window_um
    rel = c - head[:, None, :]
    along = np.einsum("fpk,fk->fp", rel, e3)
    lat = rel - along[..., None] * e3[:, None, :]
    u, v = _plane_basis(e3)
    w = np.einsum("fpk,fk->fp", lat, u) + 1j * np.einsum("fpk,fk->fp", lat, v)
    zeta = along - junction_um
    use = valid & ((s >= lo1 - 1e-9) & (s <= hi1 + 1e-9))[None, :] & (zeta > 0)
    ok = np.isfinite(e3).all(axis=1) & np.isfinite(head).all(axis=1) & (use.sum(axis=1) >= 6)
    use &= ok[:, None]
    w = np.where(use, w, 0.0)
    zeta = np.where(use, zeta, 0.0)
    if k is None:
        k = _wavenumber(w, zeta, use, static_bend, k_near)
    a, rss_frames = wave_coefficients(w, zeta, use, k, static_bend)
    ap, am = np.abs(a[:, 1]), np.abs(a[:, 2])
    beta = 0.5 * (np.angle(a[:, 1]) + np.angle(a[:, 2]))      # orientation of the major axis, mod pi
    phase = 0.5 * (np.angle(a[:, 2]) - np.angle(a[:, 1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        oop = np.abs(am - ap) / (am + ap)
    e1 = np.cos(beta)[:, None] * u + np.sin(beta)[:, None] * v
    ok &= (am + ap) > 1e-9
    e1[~ok] = np.nan
    oop[~ok] = np.nan
    phase[~ok] = np.nan
    good = np.flatnonzero(ok)
    if len(good):
        # sign continuity against a short amplitude-weighted memory of the previous frames, so that
        # one frame with a poorly defined plane (a weak or noisy wave) cannot flip the track
        weight = (ap + am) ** 2
        ref = np.zeros(3)
        for i in good.tolist():
            if e1[i] @ ref < 0:
                e1[i] = -e1[i]
            ref = 0.5 * ref + weight[i] * e1[i]
        # side convention: the flagellum bends towards +xi1 on average (mean curvature >= 0)
        y = np.einsum("fpk,fk->fp", np.where(use[..., None], lat, np.nan)[good], e1[good])
        with np.errstate(invalid="ignore"):
            bend = np.nanmean(y[:, 2:] - 2 * y[:, 1:-1] + y[:, :-2]) if y.shape[1] > 2 else 0.0
        if np.isfinite(bend) and bend < 0:
            e1 = -e1
    amplitude = np.where(ok, ap + am, np.nan)
    with np.errstate(invalid="ignore"):
        side = np.sign(np.einsum("fk,fk->f", e1, np.cos(beta)[:, None] * u + np.sin(beta)[:, None] * v))
        offset = np.real(a[:, 0] * np.exp(-1j * beta)) * side
    offset[~ok] = np.nan
    # xi1 -> -xi1 is beta -> beta + pi, which shifts the wave phase by pi: phase mod 2 pi
    phase = np.angle(np.exp(1j * (phase + np.where(side < 0, np.pi, 0.0))))
    # the rigid (linear in zeta) part of the lateral displacement, as xi1 + i xi2 components
    e1c = np.einsum("fk,fk->f", e1, u) + 1j * np.einsum("fk,fk->f", e1, v)
    return {"e1": e1, "out_of_plane": oop, "phase": phase, "amplitude": amplitude, "offset": offset,
            "rss": rss_frames, "n_points": use.sum(axis=1), "wavenumber_per_um": k,
            "tilt": np.where(ok, a[:, 0] * np.conj(e1c), np.nan), "_u": u, "_v": v, "_e1c": e1c,
            "_w": w, "_zeta": zeta, "_use": use}


def body_frames(arc: np.ndarray, c: np.ndarray, *, axis_window_um: tuple[float, float] = AXIS_WINDOW_UM,
                plane_window_um: tuple[float, float] = PLANE_WINDOW_UM, junction_um: float = 2.0,
                wavenumber_per_um: float | None = None, static_bend: bool = True,
                axis_fit: str = DEFAULT_AXIS_FIT) -> dict[str, Any]:
    """Head point, xi3, xi1 and the beat's out-of-plane ratio per frame (see the module docstring).

    Parameters
    ----------
    arc : (P,) arc positions [um], arc 0 = head centre.
    c : (F, P, 3) centreline [um], NaN = missing.
    axis_window_um : (lo, hi) arc window of the first xi3 estimate [um].
    plane_window_um : (lo, hi) arc window of the beat-plane estimate [um].
    junction_um : distance of the head-flagellum junction from the head centre along xi3 [um]
        (the origin of the amplitude envelope).
    wavenumber_per_um : wavenumber of the travelling wave [rad/um]; None = the value that best
        explains all frames (scanned from 0.3 to 3 wavelengths over the seen arc).
    static_bend : fit a static bend (a term quadratic in the axial distance) with the wave.
    axis_fit : how xi3 is found (module docstring): ``"auto"`` (default: ``"clamped"`` or
        ``"tilt"`` from the shape of the wave envelope), ``"tilt"`` (the axis about which the
        flagellum's rigid tilt does not swing with the beat), ``"clamped"`` (the head axis
        follows the junction tangent, fitted on the beat phase over all frames), ``"slope"``
        (the least-squares slope over ``axis_window_um``) or ``"tangent"`` (a parabola's tangent
        at the junction, per frame).

    Returns
    -------
    dict with ``head`` (F, 3) um, ``e3`` (F, 3), ``e1`` (F, 3) unit vectors, ``out_of_plane``
    (F,) ratio of the minor to the major amplitude of the wave (0 = planar), ``phase`` (F,) wave
    phase [rad], ``amplitude`` (F,) slope of the major amplitude per um of zeta, ``offset`` (F,)
    static lateral slope along xi1 per um of zeta, ``tilt`` (F,) complex rigid lateral slope
    (xi1 + i xi2 components, per um of zeta) of the wave fit, ``rss`` (F,) residual sum of squares
    [um^2] and ``n_points`` (F,) of the wave fit, ``axis_points`` (F,), ``wavenumber_per_um``
    (float), ``axis_fit`` (str: the method used, ``"auto"`` resolved), ``envelope_ratio``
    (float: RSS of a constant-amplitude over a growing wave, ``"auto"`` only, else NaN); NaN
    rows where undetermined.
    """
    lo3, hi3 = axis_window_um
    lo1, hi1 = plane_window_um
    if not (0 <= lo3 < hi3) or not (0 <= lo1 < hi1):
        raise ValueError(f"arc windows must be 0 <= lo < hi, got xi3 {axis_window_um}, xi1 {plane_window_um}")
    if axis_fit not in AXIS_FITS:
        raise ValueError(f"axis_fit must be one of {', '.join(map(repr, AXIS_FITS))}, got {axis_fit!r}")
    s = np.asarray(arc, float) - float(arc[0])
    valid = np.isfinite(c).all(axis=2)
    head = np.where(valid[:, :1], c[:, 0, :], np.nan)
    in3 = _axis_points(s, valid, axis_window_um)
    e3 = axis_tangent(s[None, :], c, in3, junction_um) if axis_fit == "tangent" else axis_slope(s[None, :], c, in3)
    with np.errstate(invalid="ignore"):
        e3 = e3 / np.linalg.norm(e3, axis=1, keepdims=True)
    refine = axis_fit in ("auto", "tilt", "clamped")
    fr = _frame_on_axis(s, c, valid, head, e3, plane_window_um, junction_um, wavenumber_per_um,
                        static_bend and not refine)
    envelope_ratio = np.nan
    if axis_fit == "auto":
        envelope_ratio = _envelope_ratio(fr)
        axis_fit = "clamped" if envelope_ratio < 1.0 else "tilt"
    if refine:
        if axis_fit == "clamped":
            tangent = axis_tangent(s[None, :], c, in3, junction_um)
        anchor = None
        for _ in range(REFINE_STEPS):
            u, v, e1c = fr["_u"], fr["_v"], fr["_e1c"]
            tilt = fr["tilt"]
            if axis_fit == "tilt":
                # the constant part of the head-flagellum angle is not in the data: the beat-averaged
                # tilt of the first estimate is kept, so that the refinement cannot drift
                if anchor is None:
                    anchor = phase_regression(tilt, fr["phase"], constant=True)
                target = anchor
            else:
                with np.errstate(invalid="ignore", divide="ignore"):
                    along = np.einsum("fk,fk->f", tangent, e3)
                    tan_c = (np.einsum("fk,fk->f", tangent, u) + 1j * np.einsum("fk,fk->f", tangent, v)) / along
                target = phase_regression(tilt - tan_c * np.conj(e1c), fr["phase"])
            # the lateral part of the head axis in the current frame: the rigid tilt less the one
            # the head frame has at this beat phase
            d = (tilt - target) * e1c
            # a frame that would turn by more than MAX_STEP_RAD is a faulty trace: it keeps its axis
            d = np.where(np.abs(d) <= MAX_STEP_RAD, d, 0.0)
            step = np.real(d)[:, None] * u + np.imag(d)[:, None] * v
            step = np.where(np.isfinite(step).all(axis=1, keepdims=True), step, 0.0)
            new = e3 + step
            with np.errstate(invalid="ignore"):
                e3 = new / np.linalg.norm(new, axis=1, keepdims=True)
            # the wavenumber is placed again on the new axis (a tilted axis makes the wave look shorter)
            # refined without the static bend term, which is nearly collinear with the tilt and the wave
            # when the flagellum holds less than a wavelength (the static part drops out of the step anyway)
            fr = _frame_on_axis(s, c, valid, head, e3, plane_window_um, junction_um, wavenumber_per_um, False,
                                k_near=fr["wavenumber_per_um"])
            if not np.linalg.norm(step, axis=1).max(initial=0.0) > REFINE_TOL_RAD:
                break
        fr = _frame_on_axis(s, c, valid, head, e3, plane_window_um, junction_um, wavenumber_per_um, static_bend)
    out = {"head": head, "e3": e3, "axis_points": in3.sum(axis=1), "axis_fit": axis_fit,
           "envelope_ratio": envelope_ratio}
    out.update({key: val for key, val in fr.items() if not key.startswith("_")})
    return out


def body_coordinates(c: np.ndarray, head: np.ndarray, e3: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """Centreline in the body frame: (F, P, 3) with components (xi1, xi2, xi3) [um], origin the head point."""
    e2 = np.cross(e3, e1)
    basis = np.stack([e1, e2, e3], axis=1)  # (F, 3 body axes, 3 lab)
    return np.einsum("fij,fpj->fpi", basis, c - head[:, None, :])
