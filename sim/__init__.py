"""sim: regularized-Stokeslet simulator of a swimming sperm.

Dimensionless: flagellum length 1, viscosity 1, beat phase t (2*pi per beat).
Physics only; imports nothing from ``spermtrack``.
"""

from .waveforms import KappaWaveform, Waveform, XYZWaveform
from .geometry import HEAD_PRESETS, CoarseQuadratureWarning, Discretisation, Head, species_key
from .mobility import (BodyVelocity, MobilitySolver, refinement_study, resistance_matrix,
                       rigid_resistance)
from .exact import ellipsoid_resistance

__all__ = ["Waveform", "XYZWaveform", "KappaWaveform", "Head", "Discretisation", "CoarseQuadratureWarning", "HEAD_PRESETS", "species_key",
           "MobilitySolver", "BodyVelocity", "resistance_matrix", "rigid_resistance", "refinement_study",
           "ellipsoid_resistance"]

# long-time kinematics, simulate() and track tables
from .kinematics import Motion, PeriodicVelocities, Screw, integrate_motion
from .simulate import DEFAULT_N_PHASES, Simulation, exact_observables, simulate
from .tracks import track_table

__all__ += ["PeriodicVelocities", "Motion", "Screw", "integrate_motion", "Simulation", "simulate",
            "exact_observables", "track_table", "DEFAULT_N_PHASES"]
