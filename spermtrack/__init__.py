"""spermtrack: 3D sperm-tracking data to biology.

Public entry points (see the documentation):

* :func:`spermtrack.io.read_tracks`, :func:`spermtrack.io.write_tracks`,
  :func:`spermtrack.io.validate` -- the canonical track table (:class:`Tracks`).
* :mod:`spermtrack.observables` -- precession axis, tilt angles psi, periods, helix.
* :mod:`spermtrack.classify` -- path modes SR, CR, HR, TR, SS, HL.
* :mod:`spermtrack.casa` -- 2D and 3D CASA parameters.
* :mod:`spermtrack.lut` -- lookup tables from the simulator and asymmetry inference.
* :mod:`spermtrack.viz` -- rerun recordings, movies, figures.

The names below are imported on first use (``spermtrack.Tracks`` loads pandas and scipy
then), so that ``import spermtrack`` and the command line's ``--help`` start in a fraction
of a second.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from .problems import Problem
    from .tracks import Tracks

#: Public name -> module that defines it (relative to this package).
_LAZY = {"Problem": ".problems", "Tracks": ".tracks"}

__all__ = ["__version__", "Problem", "Tracks"]


def __getattr__(name: str) -> Any:
    """Import :class:`Tracks` and :class:`Problem` on first access (module-level lazy attribute)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
