"""Error model of the measured observables, calibrated by simulation (replaces fixed floors).

The standard error that :func:`spermtrack.observables.estimate` reports for psi1..psi3 (deg)
and the rotation period is

    se = sqrt((s(spb) * se_boot)^2 + sampling(spb)^2)

(the interval ``_lo``/``_hi`` widened by the same factor), and :func:`spermtrack.lut.infer`
adds the table's own interpolation error ``lut`` in quadrature:

* ``se_boot`` -- the track's own block-bootstrap standard error (from the noise measured in
  the track and its duration);
* ``s(spb)`` -- a scale (>= 1) for the bootstrap at ``spb`` samples per beat, the ratio of the
  spread of the errors on simulated noisy tracks to their mean bootstrap standard error;
* ``sampling(spb)`` -- the error of the estimators on *noise-free* simulated tracks: the part
  of the beat a few samples per beat cannot resolve (largest near 3 samples per beat);
* ``lut`` -- the interpolation error of the table, estimated from the table itself when it
  is loaded (:func:`spermtrack.lut.infer`).

``s`` and ``sampling`` are measured by ``examples/calibration.py`` on simulated cells with
random parameters, start orientations and frame rates and stored as JSON in the package
(``spermtrack/data/error_model.json``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

OBSERVABLES = ("psi1_deg", "psi2_deg", "psi3_deg", "rot_rate")


def default_error_model_path() -> Path:
    """Path of the error model shipped with the package."""
    return Path(__file__).resolve().parent.parent / "data" / "error_model.json"


_DEFAULT: ErrorModel | None = None


def default_error_model() -> ErrorModel:
    """The shipped error model (read once)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_error_model()
    return _DEFAULT


@dataclass
class ErrorModel:
    """Calibrated extra uncertainty of the observables.

    Attributes
    ----------
    spb : ndarray
        Samples-per-beat nodes (ascending); values between nodes are interpolated in log(spb),
        outside them held at the end values.
    sampling : dict
        Observable -> noise-free error at each node (deg; ``rot_rate``: relative).
    se_scale : dict
        Observable -> bootstrap scale at each node (>= 1).
    meta : dict
        Provenance (number of simulated cells, conditions, command).
    beats, beats_scale : ndarray, dict, optional
        Track-duration nodes (in beats) and, per observable, a further bootstrap scale (>= 1) at
        each (short tracks have few blocks to resample), interpolated in log(beats).
    """

    spb: np.ndarray
    sampling: dict
    se_scale: dict
    meta: dict = field(default_factory=dict)
    beats: np.ndarray | None = None
    beats_scale: dict = field(default_factory=dict)

    def _at(self, table: dict, name: str, spb, default: float):
        spb = np.asarray(spb, float)
        if name not in table:
            return np.full(spb.shape, default)
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.interp(np.log(spb), np.log(self.spb), np.asarray(table[name], float))
        return np.where(np.isfinite(spb), v, default)

    def variance(self, name: str, se, spb, value=1.0, n_beats=None):
        """Total variance of observable ``name`` with bootstrap error ``se`` at ``spb`` samples per beat.

        Arrays broadcast. For ``rot_rate`` (and ``dT_rot``) the sampling term is relative and
        scales with ``value``.
        """
        rel = np.abs(value) if name == "rot_rate" else 1.0
        spb = np.asarray(spb, float)
        s = np.maximum(self._at(self.se_scale, name, spb, 1.0), 1.0)
        if n_beats is not None and self.beats is not None and name in self.beats_scale:
            with np.errstate(invalid="ignore", divide="ignore"):
                g = np.interp(np.log(np.asarray(n_beats, float)), np.log(self.beats), self.beats_scale[name])
            s = s * np.where(np.isfinite(g), np.maximum(g, 1.0), 1.0)
        samp = self._at(self.sampling, name, spb, 0.0) * rel
        return (s * np.asarray(se, float)) ** 2 + samp**2

    def inflate(self, name: str, point, se, lo, hi, spb, n_beats=None):
        """Calibrated ``(se, lo, hi)`` from bootstrap ones: the interval widened about ``point`` by the same factor."""
        se = np.asarray(se, float)
        total = np.sqrt(self.variance(name, se, spb, point, n_beats))
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(se > 0, total / se, 1.0)
        gap = np.where(se > 0, 0.0, total * 1.6448536269514722)  # no bootstrap spread: a normal interval
        return total, point - f * (point - lo) - gap, point + f * (hi - point) + gap

    def to_dict(self) -> dict:
        return {"spb": [float(v) for v in self.spb],
                "sampling": {k: [float(x) for x in v] for k, v in self.sampling.items()},
                "se_scale": {k: [float(x) for x in v] for k, v in self.se_scale.items()},
                "beats": None if self.beats is None else [float(v) for v in self.beats],
                "beats_scale": {k: [float(x) for x in v] for k, v in self.beats_scale.items()},
                "meta": self.meta}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def from_dict(cls, d: dict) -> "ErrorModel":
        beats = d.get("beats")
        return cls(np.asarray(d["spb"], float), d["sampling"], d["se_scale"], d.get("meta", {}),
                   None if beats is None else np.asarray(beats, float), d.get("beats_scale", {}))


def load_error_model(path: str | Path | None = None) -> ErrorModel:
    """The error model at ``path`` (JSON), or the one shipped with the package."""
    p = Path(path) if path is not None else default_error_model_path()
    try:
        return ErrorModel.from_dict(json.loads(p.read_text()))
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{p}: not a readable error model ({exc})") from exc


def samples_per_beat(row: dict) -> float:
    """Samples per beat of an observables row: fps / beat frequency (fps itself for tracks timed in beats)."""
    fps = float(row.get("fps", np.nan))
    f = float(row.get("beat_frequency_hz", np.nan))
    return fps / f if np.isfinite(f) and f > 0 else fps


def fit_error_model(records: pd.DataFrame, spb_nodes, meta: dict | None = None, min_records: int = 60,
                    beats_nodes=None) -> ErrorModel:
    """Error model from calibration records.

    Parameters
    ----------
    records : DataFrame
        One row per simulated track and observable: ``obs`` (name as in :data:`OBSERVABLES`),
        ``spb``, ``err`` (estimate - exact; ``rot_rate``: relative), ``se`` (bootstrap standard
        error, same units), ``noise_free`` (bool: a noise-free track).
    spb_nodes : sequence of float
        Nodes: each node's value comes from the records between the geometric midpoints to its
        neighbours (``se_scale``: widened to twice that until ``min_records`` noisy records).
    beats_nodes : sequence of float, optional
        Track-duration nodes (beats; needs a ``beats`` column): the remaining spread of the
        scaled errors per duration band gives ``beats_scale``.

    Notes
    -----
    ``sampling`` at a node is the RMS noise-free error in the node's neighbourhood; ``se_scale``
    the spread (standard deviation) of ``err / sqrt(se^2 + sampling^2)`` on noisy tracks, floored
    at 1; with fewer than ``min_records`` records anywhere near the node, the value pooled
    over all samples per beat.
    """
    nodes = np.asarray(spb_nodes, float)
    lo = np.r_[nodes[0], np.sqrt(nodes[:-1] * nodes[1:])]
    hi = np.r_[np.sqrt(nodes[:-1] * nodes[1:]), np.inf]
    sampling, scale = {}, {}
    for name in OBSERVABLES:
        r = records[records.obs == name]
        samp, sc = [], []
        for a, b in zip(lo, hi):
            sel = r[(r.spb >= a) & (r.spb < b)]
            nf = sel[sel.noise_free].err.dropna()
            samp.append(float(np.sqrt(np.mean(nf**2))) if len(nf) else 0.0)
            sc.append(_z_spread(r[~r.noise_free & (r.spb >= a) & (r.spb < b)], samp[-1], min_records))
            if not np.isfinite(sc[-1]):  # widen the neighbourhood
                sc[-1] = _z_spread(r[~r.noise_free & (r.spb >= a / 1.5) & (r.spb < b * 1.5)], samp[-1], min_records)
        pooled = _z_spread(r[~r.noise_free], 0.0, 10)
        sampling[name] = samp
        scale[name] = [max(1.0, v if np.isfinite(v) else (pooled if np.isfinite(pooled) else 1.0)) for v in sc]
    em = ErrorModel(nodes, sampling, scale, meta or {})
    if beats_nodes is not None and "beats" in records:
        bn = np.asarray(beats_nodes, float)
        blo = np.r_[0.0, np.sqrt(bn[:-1] * bn[1:])]
        bhi = np.r_[np.sqrt(bn[:-1] * bn[1:]), np.inf]
        em.beats, em.beats_scale = bn, {}
        for name in OBSERVABLES:
            r = records[(records.obs == name) & ~records.noise_free]
            se_cal = np.sqrt(em.variance(name, r.se.to_numpy(), r.spb.to_numpy(), 1.0))
            rr = r.assign(se=se_cal)
            out = []
            for a, b in zip(blo, bhi):
                v = _z_spread(rr[(rr.beats >= a) & (rr.beats < b)], 0.0, min_records)
                out.append(max(1.0, v) if np.isfinite(v) else 1.0)
            em.beats_scale[name] = out
    return em


def _z_spread(noisy: pd.DataFrame, samp: float, min_records: int) -> float:
    z = (noisy.err / np.sqrt(noisy.se**2 + samp**2)).replace([np.inf, -np.inf], np.nan).dropna()
    z = z[np.abs(z) < 10]  # gross failures are not a spread
    return float(np.sqrt(np.mean(z**2))) if len(z) >= min_records else np.nan
