"""The flagellar beat from a centreline: body frame per frame, beat and roll frequencies,
per-beat results, kymographs and waveform fits (see docs/flagellar-beat.md)."""
from .analysis import DEFAULT_BAND_HZ, beat_analysis, beat_frequency, cell_state, kymographs, per_beat
from .frame import body_coordinates, body_frames, centreline_array
from .roll import roll_estimate
from .fit import fit_kappa, fit_xyz, measured_asymmetry
from .spectrum import band_peak

__all__ = ["DEFAULT_BAND_HZ", "beat_analysis", "beat_frequency", "per_beat", "kymographs", "cell_state",
           "body_frames", "body_coordinates", "centreline_array", "roll_estimate", "band_peak", "fit_xyz", "fit_kappa", "measured_asymmetry"]
