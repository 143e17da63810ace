"""sim: regularized-Stokeslet simulator of a swimming sperm (SPEC s3).

Dimensionless: flagellum length 1, viscosity 1, beat phase t (2*pi per beat).
Physics only; imports nothing from ``spermtrack``.
"""

from .waveforms import KappaWaveform, Waveform, XYZWaveform
from .geometry import Discretisation, Head
from .mobility import BodyVelocity, MobilitySolver, resistance_matrix, rigid_resistance
from .exact import ellipsoid_resistance

__all__ = ["Waveform", "XYZWaveform", "KappaWaveform", "Head", "Discretisation",
           "MobilitySolver", "BodyVelocity", "resistance_matrix", "rigid_resistance",
           "ellipsoid_resistance"]
