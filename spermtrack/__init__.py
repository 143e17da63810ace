"""spermtrack: 3D sperm-tracking data to biology.

Public entry points (see README):

* :func:`spermtrack.io.read_tracks`, :func:`spermtrack.io.write_tracks`,
  :func:`spermtrack.io.validate` -- the canonical track table (:class:`Tracks`).
* :mod:`spermtrack.observables` -- precession axis, tilt angles psi, periods, helix.
* :mod:`spermtrack.classify` -- path modes SR, CR, HR, TR, SS, HL.
* :mod:`spermtrack.casa` -- 2D and 3D CASA parameters.
* :mod:`spermtrack.lut` -- lookup tables from the simulator and asymmetry inference.
* :mod:`spermtrack.viz` -- rerun recordings, movies, figures.
"""
from ._version import __version__
from .problems import Problem
from .tracks import Tracks

__all__ = ["__version__", "Problem", "Tracks"]
