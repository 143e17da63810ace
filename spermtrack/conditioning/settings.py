"""Settings of the conditioning step (one frozen object, validated once)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class ConditioningSettings:
    """How :func:`spermtrack.conditioning.condition` cleans tracks.

    Attributes
    ----------
    enabled : bool
        False: :func:`condition` returns the tracks unchanged (provenance says so).
    jump_threshold : float
        A frame-to-frame step is "large" when it exceeds the median step by more than this many
        robust standard deviations (1.4826 x the median absolute deviation of the steps, at
        least 5 % of the median step). A large step followed by a return to the path within
        ``max_jump_frames`` frames makes the frames in between *jump frames* (rejected); a large
        step with no return splits the track. ``math.inf`` disables jump detection.
    max_gap_frames : int
        Gaps (missing frames, NaN rows, rejected frames) of up to this many frames are filled;
        longer gaps split the track into segments. 0: nothing is filled.
    smooth_hz : float, optional
        Low-pass the positions with this cutoff (Hz, or per time unit of the table): a
        4th-order Butterworth filter run forwards and backwards (zero phase). None: no smoothing.
    smooth_beats : float, optional
        Alternative to ``smooth_hz``: the cutoff period in beats, i.e. a cutoff frequency of
        ``beat_frequency / smooth_beats`` (0.5: twice the beat frequency). Needs the beat
        frequency in the metadata.
    trace_start_tolerance_um : float
        With a flagellum centreline: a frame whose trace starts further than this down the
        previous accepted frame's flagellum (arclength of the nearest previous trace point to
        this frame's first point) is a *late trace start* and is rejected (um).
    max_jump_frames : int
        Longest run of displaced frames that counts as a jump excursion (frames).
    min_segment_frames : int
        Segments shorter than this (frames) after splitting are dropped, with a Problem.
    detect_motility : bool
        Classify every track as motile / immotile / drifting (:func:`motility_state`).

    Notes
    -----
    Defaults suit 50-1000 Hz recordings of free-swimming cells; rates and lengths are in the
    table's units (frames, um).
    """

    enabled: bool = True
    jump_threshold: float = 10.0
    max_gap_frames: int = 5
    smooth_hz: float | None = None
    smooth_beats: float | None = None
    trace_start_tolerance_um: float = 5.0
    max_jump_frames: int = 25
    min_segment_frames: int = 3
    detect_motility: bool = True

    def __post_init__(self) -> None:
        def positive(name: str, allow_inf: bool = False) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or v <= 0 or (
                    math.isinf(v) and not allow_inf):
                raise ValueError(f"conditioning: {name} must be a positive{'' if allow_inf else ' finite'} number, "
                                 f"got {v!r}")

        positive("jump_threshold", allow_inf=True)
        positive("trace_start_tolerance_um")
        for name, low in (("max_gap_frames", 0), ("max_jump_frames", 1), ("min_segment_frames", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"conditioning: {name} must be an integer >= {low}, got {v!r}")
        for name in ("smooth_hz", "smooth_beats"):
            if getattr(self, name) is not None:
                positive(name)
        if self.smooth_hz is not None and self.smooth_beats is not None:
            raise ValueError("conditioning: give smooth_hz or smooth_beats, not both")

    @classmethod
    def from_options(cls, **kwargs) -> "ConditioningSettings":
        """Settings from keyword options (e.g. CLI values); ``None`` values keep the defaults.

        Integers given as whole floats (``5.0``) are accepted for the frame counts; unknown
        names, non-finite or out-of-range values raise ``ValueError`` naming the option.
        """
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(kwargs) - set(known))
        if unknown:
            raise ValueError(f"conditioning: unknown option(s) {unknown}; known: {sorted(known)}")
        clean = {}
        for k, v in kwargs.items():
            if v is None:
                continue
            if k in ("max_gap_frames", "max_jump_frames", "min_segment_frames"):
                if isinstance(v, float) and v.is_integer():
                    v = int(v)
            elif k in ("enabled", "detect_motility"):
                if not isinstance(v, bool):
                    raise ValueError(f"conditioning: {k} must be true or false, got {v!r}")
            else:
                try:
                    v = float(v)
                except (TypeError, ValueError):
                    raise ValueError(f"conditioning: {k} must be a number, got {v!r}") from None
            clean[k] = v
        return cls(**clean)

    @classmethod
    def coerce(cls, value: "ConditioningSettings | dict | bool | None") -> "ConditioningSettings | None":
        """``None``/``False`` -> None (no conditioning); ``True`` -> defaults; a dict -> :meth:`from_options`."""
        if value is None or value is False:
            return None
        if value is True:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            return cls.from_options(**value)
        raise TypeError(f"conditioning must be ConditioningSettings, a dict, True/False or None, got {type(value).__name__}")

    def to_dict(self) -> dict:
        """JSON-able settings (infinite thresholds as the string "inf")."""
        return {k: ("inf" if isinstance(v, float) and math.isinf(v) else v) for k, v in asdict(self).items()}
