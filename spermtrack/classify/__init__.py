"""Path modes of 3D sperm tracks: SR, CR, HR, TR, SS, HL (Daloglu et al. 2018).

* :func:`path_features` -- documented geometric features of each track (:mod:`.features`);
* :func:`rule_mode` -- the written definition of the modes, a decision list (:mod:`.rules`);
* :class:`PathModeClassifier` -- scikit-learn model trained on simulated tracks labelled by
  the rules, robust to noise, frame rate and duration (:mod:`.model`, :mod:`.library`);
* :func:`classify` -- mode, confidence, class probabilities and features per track.
"""
from .driver import classify
from .features import FEATURE_COLUMNS, MODEL_FEATURES, path_features, track_features
from .model import PathModeClassifier, default_classifier
from .rules import DEFAULT_RULES, MODE_NAMES, MODES, UNCLASSIFIED, ModeRules, rule_mode

__all__ = ["classify", "path_features", "track_features", "rule_mode", "ModeRules", "DEFAULT_RULES",
           "PathModeClassifier", "default_classifier", "MODES", "MODE_NAMES", "UNCLASSIFIED",
           "FEATURE_COLUMNS", "MODEL_FEATURES"]
