"""Beat frequency from the head's lateral oscillation (spectral peak).

The signals are exactly beat-periodic for a steady swimmer, so their spectra have lines
at the beat frequency and its harmonics only: the head velocity in the body frame when
the full orientation is known; otherwise quantities that do not change under the screw
motion -- the head speed and, with the head axis e3, the axial speed and the turning rate
of e3 -- with a check for a weaker fundamental at half the peak frequency (a symmetric
beat modulates the speed twice per beat). Lab-frame velocity components would not do:
the revolution about the central axis splits their beat line into f +- f_rev.
"""
from __future__ import annotations

import numpy as np
from scipy import fft


def _parabolic(pm: np.ndarray, p0: np.ndarray, pp: np.ndarray) -> np.ndarray:
    """Offset (in grid steps) of the vertex of the parabola through three log-powers."""
    a, b, c = np.log(pm + 1e-300), np.log(p0 + 1e-300), np.log(pp + 1e-300)
    den = a - 2 * b + c
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(den < 0, 0.5 * (a - c) / den, 0.0)
    return np.clip(d, -1, 1)


def spectral_peak_frequency(signal: np.ndarray, fps: np.ndarray, min_cycles: float = 2.0,
                            pad: int = 4, subharmonic: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Frequency of the strongest spectral line of a multi-component signal.

    Parameters
    ----------
    signal : (B, N, C) uniformly sampled signal (e.g. velocity components).
    fps : (B,) sampling rate [1/time unit].
    min_cycles : lowest frequency searched, in cycles per track duration.
    pad : zero padding factor of the FFT before the local refinement.
    subharmonic : if given, a line at half the peak frequency with at least this fraction
        of the peak power is taken instead (signals whose fundamental may be weaker than
        the second harmonic, e.g. the speed of a symmetric beat).

    Returns
    -------
    f : (B,) peak frequency [1/time unit] (NaN when no peak is found).
    prominence : (B,) peak power over the median power (a quality figure).

    Notes
    -----
    Hann window, zero-padded FFT, then the power is evaluated on a 1/16-bin grid around
    the peak by a direct DFT and a parabola through the log power gives the vertex.
    """
    B, N, C = signal.shape
    x = signal - signal.mean(axis=1, keepdims=True)
    win = np.hanning(N)[None, :, None]
    xw = x * win
    n_fft = fft.next_fast_len(pad * N)
    spec = fft.rfft(xw, n=n_fft, axis=1)
    power = (np.abs(spec) ** 2).sum(axis=2)  # (B, F)
    lo = int(np.ceil(min_cycles * pad))
    power_s = power.copy()
    power_s[:, : max(lo, 1)] = 0
    power_s[:, -1] = 0
    k = np.argmax(power_s, axis=1)
    bi = np.arange(B)
    if subharmonic is not None:
        half = np.rint(k / 2).astype(int)
        offs = np.arange(-pad, pad + 1)[None, :]
        idx = np.clip(half[:, None] + offs, 1, power.shape[1] - 1)
        ph = power_s[bi[:, None], idx]
        cand = idx[bi, np.argmax(ph, axis=1)]
        k = np.where(ph.max(axis=1) >= subharmonic * power_s[bi, k], cand, k)
    k = np.clip(k, 1, power.shape[1] - 2)
    step = k + _parabolic(power[bi, k - 1], power[bi, k], power[bi, k + 1])  # in padded bins
    # local refinement on a fine grid (1/16 of an unpadded bin) by direct DFT
    fine = step[:, None] / n_fft + (np.arange(-4, 5)[None, :] / (16 * N))  # cycles/sample
    n = np.arange(N)
    ph = np.exp(-2j * np.pi * fine[:, :, None] * n[None, None, :])  # (B, 9, N)
    pw = (np.abs(np.einsum("bfn,bnc->bfc", ph, xw)) ** 2).sum(axis=2)
    m = np.clip(np.argmax(pw, axis=1), 1, pw.shape[1] - 2)
    d = _parabolic(pw[bi, m - 1], pw[bi, m], pw[bi, m + 1])
    f_cyc = fine[bi, m] + d / (16 * N)
    prominence = power[bi, k] / np.maximum(np.median(power, axis=1), 1e-300)
    f = f_cyc * fps
    f = np.where(np.isfinite(f) & (power[bi, k] > 0), f, np.nan)
    return f, prominence
