"""CASA in 3D and 2D: VCL, VSL, VAP, LIN, STR, WOB, ALH, BCF, their 2D-3D deviation,
WHO grade and hyperactivation from each, and where the two disagree.

>>> from spermtrack.casa import casa
>>> table = casa(tracks, fps=100, view_axis="z")          # doctest: +SKIP

* :func:`casa` -- per-track table over a :class:`~spermtrack.Tracks`.
* :func:`casa_parameters` -- the parameters of one ``(n, 2|3)`` path (same code in 2D and 3D).
* :class:`CasaThresholds`, :func:`motility_grade`, :func:`is_hyperactivated` -- the classes.
* :func:`project`, :func:`view_basis` -- the microscope projection.

Definitions, the BCF direction in 3D and the openCASA compatibility mode:
:mod:`spermtrack.casa.parameters`.
"""
from .classes import GRADES, CasaThresholds, is_hyperactivated, motility_grade
from .driver import COLUMNS, casa, default_window_s, resolve_fps
from .geometry import project, view_basis
from .parameters import PARAMETERS, casa_parameters, window_frames

__all__ = ["casa", "casa_parameters", "CasaThresholds", "motility_grade", "is_hyperactivated", "GRADES",
           "PARAMETERS", "COLUMNS", "project", "view_basis", "window_frames", "resolve_fps", "default_window_s"]
