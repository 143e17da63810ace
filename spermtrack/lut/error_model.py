"""Error model of the measured observables, calibrated by simulation (replaces fixed floors).

The inference treats each measured observable (psi1..psi3 in deg, the rotation rate
1/dT_rot in rotations per beat) as Gaussian about the table's prediction with variance

    var = (s(spb) * se)^2 + sampling(spb)^2 + lut^2

* ``se`` -- the track's own bootstrap standard error (from the noise measured in the track
  and its duration: :func:`spermtrack.observables.estimate`);
* ``s(spb)`` -- a scale (>= 1) for the bootstrap at ``spb`` samples per beat, the ratio of the
  spread of the errors on simulated noisy tracks to their mean bootstrap standard error;
* ``sampling(spb)`` -- the error of the estimators on *noise-free* simulated tracks: the part
  of the beat a few samples per beat cannot resolve (largest near 3 samples per beat);
* ``lut`` -- the interpolation error of the table: the RMS difference between the table's
  interpolated prediction and the simulator's exact value at parameters off the grid, per
  family.

All three are measured by ``examples/calibration.py`` on simulated cells with random
parameters, start orientations and frame rates and stored as JSON in the package
(``spermtrack/data/error_model.json``) with the hash of the table they were measured on.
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
    lut : dict
        Family -> observable -> table interpolation error (deg; ``rot_rate``: relative).
    meta : dict
        Provenance (LUT content hash, number of simulated cells, command).
    """

    spb: np.ndarray
    sampling: dict
    se_scale: dict
    lut: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def _at(self, table: dict, name: str, spb: float, default: float) -> float:
        if name not in table or not np.isfinite(spb):
            return default
        return float(np.interp(np.log(spb), np.log(self.spb), np.asarray(table[name], float)))

    def variance(self, name: str, se: float, spb: float, family: str | None = None, value: float = 1.0) -> float:
        """Total variance of observable ``name`` with bootstrap error ``se`` at ``spb`` samples per beat.

        For ``rot_rate`` the sampling and LUT terms are relative and scale with ``value``.
        """
        rel = abs(value) if name == "rot_rate" else 1.0
        s = max(self._at(self.se_scale, name, spb, 1.0), 1.0)
        samp = self._at(self.sampling, name, spb, 0.0) * rel
        lut = float(self.lut.get(family, {}).get(name, 0.0)) * rel if family else 0.0
        return (s * se) ** 2 + samp**2 + lut**2

    def to_dict(self) -> dict:
        return {"spb": [float(v) for v in self.spb],
                "sampling": {k: [float(x) for x in v] for k, v in self.sampling.items()},
                "se_scale": {k: [float(x) for x in v] for k, v in self.se_scale.items()},
                "lut": {f: {k: float(x) for k, x in d.items()} for f, d in self.lut.items()},
                "meta": self.meta}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def from_dict(cls, d: dict) -> "ErrorModel":
        return cls(np.asarray(d["spb"], float), d["sampling"], d["se_scale"], d.get("lut", {}), d.get("meta", {}))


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


def fit_error_model(records: pd.DataFrame, spb_nodes, lut_errors: dict | None = None,
                    meta: dict | None = None) -> ErrorModel:
    """Error model from calibration records.

    Parameters
    ----------
    records : DataFrame
        One row per simulated track and observable: ``obs`` (name as in :data:`OBSERVABLES`),
        ``spb``, ``err`` (estimate - exact; ``rot_rate``: relative), ``se`` (bootstrap standard
        error, same units), ``noise_free`` (bool: a noise-free track).
    spb_nodes : sequence of float
        Node edges: each node's value comes from the records between it and its neighbours.
    lut_errors : dict, optional
        Family -> observable -> RMS table interpolation error.

    Notes
    -----
    ``sampling`` at a node is the RMS noise-free error in the node's neighbourhood; ``se_scale``
    the spread of ``err / sqrt(se^2 + sampling^2)`` on noisy tracks (robust: 1.4826 MAD),
    floored at 1.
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
            noisy = sel[~sel.noise_free]
            z = (noisy.err / np.sqrt(noisy.se**2 + samp[-1] ** 2)).replace([np.inf, -np.inf], np.nan).dropna()
            sc.append(max(1.0, float(1.4826 * np.median(np.abs(z - np.median(z))))) if len(z) >= 10 else 1.0)
        sampling[name], scale[name] = samp, sc
    return ErrorModel(nodes, sampling, scale, lut_errors or {}, meta or {})
