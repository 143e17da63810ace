"""Motility classes from CASA values (SPEC s7): WHO grade and hyperactivation.

Both take values in µm and seconds; :func:`spermtrack.casa.casa` dimensionalises
simulated tracks (flagellum lengths per beat) before calling them.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Literal

GRADES = ("rapid", "slow", "non-progressive")


@dataclass(frozen=True)
class CasaThresholds:
    """Class thresholds (defaults: SPEC s7; WHO grades, human hyperactivation at 60 Hz).

    Attributes
    ----------
    rapid_um_s : float
        Progressive speed at or above which a cell is "rapid" (WHO grade a), µm/s.
    slow_um_s : float
        Progressive speed at or above which a cell is "slow" progressive (grade b); below it
        "non-progressive" (grade c), µm/s.
    progressive_velocity : {"VAP", "VSL"}
        Which velocity is the "progressive speed". Default VAP: the speed along the average
        path, which counts a cell swimming "linearly or in a large circle" (WHO) as
        progressive, and leaves out the beat-scale wiggle that VCL includes. VSL (net
        displacement over the whole track) penalises circling and depends on track length.
    hyper_vcl_um_s : float
        Hyperactivation needs VCL at or above this, µm/s.
    hyper_lin : float
        ... and LIN at or below this (fraction: 0.5 = 50 %).
    hyper_alh_um : float
        ... and ALH_mean at or above this, µm.

    Notes
    -----
    Hyperactivation criteria depend on the frame rate (VCL and ALH rise with fps); the
    defaults are for human sperm at 60 Hz (Mortimer & Swan).
    """

    rapid_um_s: float = 25.0
    slow_um_s: float = 5.0
    progressive_velocity: Literal["VAP", "VSL"] = "VAP"
    hyper_vcl_um_s: float = 150.0
    hyper_lin: float = 0.5
    hyper_alh_um: float = 7.0

    def __post_init__(self) -> None:
        if self.progressive_velocity not in ("VAP", "VSL"):
            raise ValueError(f"progressive_velocity must be 'VAP' or 'VSL', got {self.progressive_velocity!r}")
        if not self.slow_um_s <= self.rapid_um_s:
            raise ValueError(f"slow_um_s ({self.slow_um_s}) must not exceed rapid_um_s ({self.rapid_um_s})")

    @classmethod
    def from_any(cls, value: "CasaThresholds | dict | None") -> "CasaThresholds":
        """``None`` -> defaults; a dict -> thresholds with those fields replaced (unknown keys are an error)."""
        if value is None:
            return cls()
        if isinstance(value, CasaThresholds):
            return value
        if not isinstance(value, dict):
            raise TypeError(f"CASA thresholds must be CasaThresholds, a dict or None, got {type(value).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = set(value) - known
        if unknown:
            raise ValueError(f"unknown CASA threshold(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**value)

    def to_dict(self) -> dict:
        return asdict(self)


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def motility_grade(progressive_um_s: float, thresholds: CasaThresholds | None = None) -> str | None:
    """WHO grade from the progressive speed (µm/s): "rapid", "slow", "non-progressive"; None if unknown."""
    th = thresholds or CasaThresholds()
    if _missing(progressive_um_s):
        return None
    if progressive_um_s >= th.rapid_um_s:
        return "rapid"
    if progressive_um_s >= th.slow_um_s:
        return "slow"
    return "non-progressive"


def is_hyperactivated(vcl_um_s: float, lin: float, alh_um: float, thresholds: CasaThresholds | None = None) -> bool | None:
    """VCL ≥ 150 µm/s and LIN ≤ 0.5 and ALH ≥ 7 µm (defaults); None when a value is unknown."""
    th = thresholds or CasaThresholds()
    if any(_missing(v) for v in (vcl_um_s, lin, alh_um)):
        return None
    return bool(vcl_um_s >= th.hyper_vcl_um_s and lin <= th.hyper_lin and alh_um >= th.hyper_alh_um)
