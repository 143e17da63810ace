"""Rule-based definitions of the six path modes (Daloglu et al. 2018): a decision list on the features.

No public code defines the modes numerically; this module does. The first rule that
matches decides (features from :func:`spermtrack.classify.path_features`):

1. ``feature_status`` not ``"ok"`` (too short, too coarse, 2D, ...): **unclassified**.
2. ``roll_deg_per_beat < roll_still`` (2e-4 deg/beat) or ``roll_significance < 5`` (the
   turning is not resolved): **SR**, straight ribbon. The path does not turn: a wiggle in a fixed plane along
   a straight line (planar symmetric beat).
3. ``pitch_angle_deg < pitch_flat`` (5 deg) and ``ribbon_twist_deg_per_beat < twist_flat``
   (1 deg/beat): **CR**, circular ribbon. The path turns but does not advance along its axis
   and the ribbon stays in the plane of the turn: the ribbon closes on a circle in its own
   plane (planar asymmetric beat, however weak the asymmetry).
4. ``avg_radius_ratio >= revolving`` (1): the average path revolves round the central axis
   farther out than the wiggle reaches (global revolution):

   a. ``loop_rate >= loops`` (0.5 per beat): **HL**, helical loop -- small self-intersecting
      loops riding on the revolution;
   b. otherwise **HR**, helical ribbon -- a ribbon wound on a large helix.
5. The average path runs along the axis (the projection on the plane normal to the axis
   passes through the middle):

   a. ``roll_deg_per_beat >= roll_fast`` (30 deg/beat, one turn in 12 beats or less):
      **SS**, spinning star -- fast revolution, star-like strokes through the middle;
   b. otherwise **TR**, twisted ribbon -- straight axis, the ribbon plane turns slowly.

The thresholds are the fields of :class:`ModeRules`; change them there (never inline).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from .features import features_ok

#: The six modes, in the order of the probability columns.
MODES = ["SR", "CR", "HR", "TR", "SS", "HL"]
UNCLASSIFIED = "unclassified"
MODE_NAMES = {"SR": "straight ribbon", "CR": "circular ribbon", "HR": "helical ribbon",
              "TR": "twisted ribbon", "SS": "spinning star", "HL": "helical loop"}


@dataclass(frozen=True)
class ModeRules:
    """Thresholds of the decision list (see the module docstring).

    Attributes
    ----------
    roll_still : float
        deg/beat; below it the path does not turn (SR).
    resolved : float
        ``roll_significance`` below which the turning is not resolved (SR).
    pitch_flat : float
        deg; average path flatter than this closes on a circle (CR) ...
    twist_flat : float
        deg/beat; ... provided its ribbon plane turns slower than this.
    revolving : float
        average-path radius / wiggle amplitude at and above which the path revolves (HR, HL).
    loops : float
        local loops per beat at and above which a revolving path is HL.
    roll_fast : float
        deg/beat at and above which an axial path is SS.
    """

    roll_still: float = 2e-4
    resolved: float = 5.0
    pitch_flat: float = 5.0
    twist_flat: float = 1.0
    revolving: float = 1.0
    loops: float = 0.5
    roll_fast: float = 30.0

    def to_dict(self) -> dict:
        return asdict(self)


DEFAULT_RULES = ModeRules()


def rule_mode(features: pd.DataFrame, rules: ModeRules = DEFAULT_RULES) -> pd.Series:
    """Mode of every track by the decision list (module docstring).

    Parameters
    ----------
    features : DataFrame
        Output of :func:`spermtrack.classify.path_features` (needs ``feature_status`` and the
        columns named in the rules).
    rules : ModeRules
        Thresholds.

    Returns
    -------
    Series of ``"SR" "CR" "HR" "TR" "SS" "HL"`` or ``"unclassified"``, indexed like
    ``features``.
    """
    f = features
    ok = features_ok(f)
    roll = f["roll_deg_per_beat"].to_numpy(float)
    still = (roll < rules.roll_still) | (f["roll_significance"].to_numpy(float) < rules.resolved)
    flat = ((f["pitch_angle_deg"].to_numpy(float) < rules.pitch_flat)
            & (f["ribbon_twist_deg_per_beat"].to_numpy(float) < rules.twist_flat))
    revolving = f["avg_radius_ratio"].to_numpy(float) >= rules.revolving
    loops = f["loop_rate"].to_numpy(float) >= rules.loops
    fast = roll >= rules.roll_fast
    mode = np.select(
        [~ok, still, flat, revolving & loops, revolving, fast],
        [UNCLASSIFIED, "SR", "CR", "HL", "HR", "SS"],
        default="TR",
    )
    return pd.Series(mode, index=features.index, name="mode")
