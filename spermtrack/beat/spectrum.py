"""Beat frequency from body-frame shape signals: a band-limited spectral peak with a status.

The signals (e.g. the tangent angle of the flagellum at several arclengths, in the body frame)
are beat-periodic whatever the cell's roll, so their spectrum has lines at the beat frequency
f and its harmonics only -- unlike lab-frame signals, where a rolling cell's beat appears at
f +- f_roll. Each signal is linearly detrended, normalised to unit variance, Hann windowed and
zero padded; the power spectra are summed and the strongest line inside the search band is
refined by a parabola through the log power.

Status (never a silent answer at the band edge):

* ``ok``;
* ``band_edge``: the in-band maximum lies within one resolution bin (fps / frames) of an edge;
* ``outside_band``: a line outside the band is stronger than the in-band one;
* ``ambiguous``: a second in-band line, not a harmonic of the first, has at least
  ``ambiguity_ratio`` of its power;
* ``too_short``: fewer than two periods of the lowest band frequency are recorded;
* ``no_signal``: nothing usable.

When the line at half the peak frequency (inside the band) has at least ``subharmonic_ratio`` of
the peak power, it is taken as the fundamental (curvature signals of an asymmetric beat carry a
strong second harmonic).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy import fft
from scipy.signal import find_peaks


def fill_gaps(x: np.ndarray) -> np.ndarray:
    """Linear interpolation of NaN samples along axis 0, per column (edges: nearest value)."""
    x = np.array(x, float)
    idx = np.arange(len(x))
    for j in range(x.shape[1]):
        ok = np.isfinite(x[:, j])
        if ok.sum() >= 2 and not ok.all():
            x[~ok, j] = np.interp(idx[~ok], idx[ok], x[ok, j])
        elif ok.sum() < 2:
            x[:, j] = np.nan
    return x


def band_peak(signals: np.ndarray, fps: float, band_hz: tuple[float, float], *, pad: int = 16,
              ambiguity_ratio: float = 0.5, subharmonic_ratio: float = 0.2, expected_hz: float | None = None,
              expected_tolerance: float = 0.15) -> dict:
    """Strongest spectral line of ``signals`` (F, M) (NaN = missing) inside ``band_hz``.

    Parameters
    ----------
    signals : (F, M) uniformly sampled signals at ``fps`` [Hz]; columns with < 2 samples are ignored.
    fps : sampling rate [Hz].
    band_hz : (lo, hi) search band [Hz].
    pad : zero-padding factor.
    ambiguity_ratio, subharmonic_ratio : see the module docstring.
    expected_hz : an independent rough estimate of the fundamental (e.g. the phase rate of the
        travelling wave); when given, the in-band line within ``expected_tolerance`` (relative)
        of it is taken instead of the strongest one (and the subharmonic rule is not used); the
        note says so when that is not the strongest line.

    Returns
    -------
    dict with ``frequency_hz`` (NaN for ``no_signal``), ``status`` (see module), ``note`` (words),
    ``confidence`` (0..1: share of the in-band power within one resolution bin of the line),
    ``resolution_hz``, ``se_hz`` (standard error from the per-signal peak spread, NaN with one
    signal), ``second_hz`` and ``second_ratio`` (next in-band line and its relative power) and
    ``strongest_hz`` (strongest line anywhere).
    """
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (0 <= lo < hi):
        raise ValueError(f"band must be 0 <= lo < hi [Hz], got {band_hz}")
    out: dict[str, Any] = {"frequency_hz": np.nan, "status": "no_signal", "note": "", "confidence": 0.0, "resolution_hz": np.nan,
           "se_hz": np.nan, "second_hz": np.nan, "second_ratio": np.nan, "strongest_hz": np.nan}
    x = fill_gaps(np.asarray(signals, float).reshape(len(signals), -1))
    x = x[:, np.isfinite(x).all(axis=0)]
    n = len(x)
    if n < 8 or x.shape[1] == 0:
        out["note"] = "fewer than 8 frames or no usable signal"
        return out
    tt = np.arange(n) - (n - 1) / 2
    x = x - x.mean(axis=0) - np.outer(tt, (tt @ (x - x.mean(axis=0))) / (tt @ tt))
    sd = x.std(axis=0)
    x = x[:, sd > 1e-12] / sd[sd > 1e-12]
    if x.shape[1] == 0:
        out["note"] = "the shape signals do not change"
        return out
    res = fps / n
    out["resolution_hz"] = res
    n_fft = fft.next_fast_len(pad * n)
    per = np.abs(fft.rfft(x * np.hanning(n)[:, None], n=n_fft, axis=0)) ** 2  # (K, M)
    power = per.sum(axis=1)
    freq = np.fft.rfftfreq(n_fft, 1.0 / fps)
    power[freq < 0.5 * res] = 0.0
    peaks, _ = find_peaks(power)
    if len(peaks) == 0:
        out["note"] = "no spectral line"
        return out
    strongest = peaks[np.argmax(power[peaks])]
    out["strongest_hz"] = float(freq[strongest])
    inband = np.flatnonzero((freq >= lo) & (freq <= hi))
    if len(inband) == 0:
        out["status"], out["note"] = "band_edge", f"the band {lo:g}-{hi:g} Hz holds no spectral sample"
        return out
    cand = peaks[(freq[peaks] >= lo) & (freq[peaks] <= hi)]
    edge_max = inband[np.argmax(power[inband])]
    if len(cand) == 0 or power[edge_max] > power[cand].max() * (1 + 1e-9):
        k = edge_max  # the in-band maximum is at an edge: a line outside leaks in
    else:
        k = cand[np.argmax(power[cand])]

    def refine(p: np.ndarray, i: int) -> float:
        if 0 < i < len(p) - 1:
            a, b, c = np.log(p[i - 1: i + 2] + 1e-300)
            den = a - 2 * b + c
            d = 0.5 * (a - c) / den if den < 0 else 0.0
            return float(freq[i] + np.clip(d, -1, 1) * (freq[1] - freq[0]))
        return float(freq[i])

    half = freq[k] / 2
    if expected_hz is not None and np.isfinite(expected_hz) and expected_hz > 0 and len(cand):
        near = cand[np.abs(freq[cand] - expected_hz) <= max(expected_tolerance * expected_hz, res)]
        if len(near):
            j = near[np.argmax(power[near])]
            if j != k:
                out["note"] = (f"the strongest in-band line ({freq[k]:.3g} Hz) is not the fundamental of the "
                               f"travelling wave ({expected_hz:.3g} Hz); ")
            k = j
        else:
            out["note"] = f"no spectral line near the travelling wave's rate ({expected_hz:.3g} Hz); "
    elif half >= lo and len(cand):
        near = cand[np.abs(freq[cand] - half) <= res]
        if len(near) and power[near].max() >= subharmonic_ratio * power[k]:
            k = near[np.argmax(power[near])]
            out["note"] = "the line at half the strongest in-band frequency is taken as the fundamental; "
    f = refine(power, k)
    out["frequency_hz"] = f
    lobe = np.abs(freq[inband] - f) <= res
    out["confidence"] = float(power[inband][lobe].sum() / max(power[inband].sum(), 1e-300))
    # per-signal estimates near the line -> standard error
    win = np.flatnonzero(np.abs(freq - f) <= res)
    if x.shape[1] > 1 and len(win) >= 3:
        fj = np.array([refine(per[:, j], win[np.argmax(per[win, j])]) for j in range(x.shape[1])])
        out["se_hz"] = float(np.std(fj, ddof=1) / np.sqrt(len(fj)))
    others = [p for p in cand if abs(freq[p] - f) > 1.5 * res
              and min(abs(freq[p] / f - m) for m in (0.5, 2.0, 3.0, 1.5)) * f > 1.5 * res]
    if others:
        j = max(others, key=lambda p: power[p])
        out["second_hz"], out["second_ratio"] = float(freq[j]), float(power[j] / power[k])
    if n / fps < 2.0 / max(lo, f if np.isfinite(f) else lo, 1e-12):
        out["status"], out["note"] = "too_short", out["note"] + f"{n / fps:.3g} s holds fewer than two periods"
    elif power[strongest] > 2 * power[k] and not lo <= freq[strongest] <= hi:
        out["status"] = "outside_band"
        out["note"] += (f"the strongest line is at {freq[strongest]:.3g} Hz, outside the band {lo:g}-{hi:g} Hz; "
                        f"the in-band value {f:.3g} Hz is not the beat")
    elif f - lo < res or hi - f < res:
        out["status"] = "band_edge"
        out["note"] += f"{f:.3g} Hz lies within one resolution bin ({res:.2g} Hz) of the band {lo:g}-{hi:g} Hz"
    elif np.isfinite(out["second_ratio"]) and out["second_ratio"] >= ambiguity_ratio:
        out["status"] = "ambiguous"
        out["note"] += (f"two comparable lines: {f:.3g} Hz and {out['second_hz']:.3g} Hz "
                        f"(power ratio {out['second_ratio']:.2f})")
    else:
        out["status"] = "ok"
    out["note"] = out["note"].rstrip("; ")
    return out
