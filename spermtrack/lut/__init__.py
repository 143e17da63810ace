"""Lookup tables from the simulator and waveform-asymmetry inference (from the head's tilt angles psi).

>>> from spermtrack import lut
>>> grid = lut.Grid(model="xyz", k=2*np.pi, B=np.linspace(0, .5, 11), alpha=np.geomspace(1e-3, 1, 25))
>>> table = lut.build(grid, output="lut.parquet", workers=2)        # or scheduler="tcp://host:8786"
>>> table = lut.load()                                              # the bundled default LUT
>>> res = lut.infer(observables, table)                             # observables.estimate(...) output

Modules: :mod:`.grid` (grids), :mod:`.build` (parallel build, resume), :mod:`.point`
(what one grid point computes), :mod:`.store` (Parquet format, content hash, load),
:mod:`.infer` (likelihood inference).
"""
from .build import DEFAULT_TRACK, build
from .grid import Grid, default_grids, parse_axis, parse_k
from .infer import best_family, infer
from .store import LUT, LUTError, default_lut_path, load

__all__ = ["Grid", "default_grids", "parse_axis", "parse_k", "build", "DEFAULT_TRACK", "LUT", "LUTError",
           "load", "default_lut_path", "infer", "best_family"]
