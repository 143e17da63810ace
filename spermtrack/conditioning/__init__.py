"""Track conditioning: one documented cleaning step every command can apply.

>>> from spermtrack.conditioning import ConditioningSettings, condition
>>> clean = condition(tracks, ConditioningSettings(max_gap_frames=5))   # doctest: +SKIP

* :class:`ConditioningSettings` -- the settings (``from_options`` validates CLI values);
* :func:`condition` -- reject jump frames and late trace starts, fill short gaps (spline and
  Slerp), split at long gaps, optional low-pass; provenance in ``meta["conditioning"]``;
* :func:`motility_state` -- motile / immotile / drifting per track.
"""
from .core import condition, conditioning_counts
from .motility import motility_state
from .settings import ConditioningSettings

__all__ = ["ConditioningSettings", "condition", "conditioning_counts", "motility_state"]
