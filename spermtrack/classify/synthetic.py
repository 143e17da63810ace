"""Analytic screw-periodic tracks, one family per path mode (tests, docs, atlas).

Every swimmer's head path has the form (a steady swimmer repeats its motion one beat later, moved by a screw)
``x(tau) = R_z(theta tau) [c + w(tau)] + h tau e_z``: a beat-periodic wiggle ``w`` about an
average-path point ``c``, carried round the z axis by ``theta`` per beat while advancing
``h`` per beat. :func:`screw_track` builds such a path; :data:`MODE_EXAMPLES` gives one
parameter set per mode (lengths in flagellum lengths, like the simulator's output).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from ..orientation import rotation_columns
from ..tracks import Tracks


def screw_track(roll_deg_per_beat: float, advance: float, radius: float, wiggle=(0.05, 0.0, 0.0),
                beats: float = 20.0, fps: float = 100.0, beat_hz: float = 10.0, scale_um: float = 45.0,
                noise_um: float = 0.0, rotation: Rotation | None = None, offset=(0.0, 0.0, 0.0),
                t0: float = 0.0, track_id: str = "synthetic", seed=None) -> pd.DataFrame:
    """One analytic track (canonical columns, positions in um, time in s, with orientation).

    Parameters
    ----------
    roll_deg_per_beat : float
        Rotation ``theta`` about the axis (z) per beat, degrees.
    advance : float
        Advance ``h`` along the axis per beat (flagellum lengths).
    radius : float
        Distance of the average path from the axis (flagellum lengths), along u.
    wiggle : (a_u, a_v, a_w)
        Wiggle amplitudes in the co-rotating frame: ``a_u cos(2 pi tau)`` radially,
        ``a_v sin(2 pi tau)`` tangentially and ``a_w sin(2 pi tau)`` along the axis.
    beats, fps, beat_hz : float
        Duration (beats), frame rate (1/s), beat frequency (Hz).
    scale_um : float
        Flagellum length (um per length unit).
    noise_um : float
        Gaussian position noise per coordinate (um).
    rotation, offset, t0 :
        Rigid motion applied to the whole track (lab frame) and time shift.
    """
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(int(np.floor(beats / beat_hz * fps)) + 1) / fps
    tau = (t - t0) * beat_hz
    a_u, a_v, a_w = wiggle
    ph = 2 * np.pi * tau
    local = np.column_stack([radius + a_u * np.cos(ph), a_v * np.sin(ph), a_w * np.sin(ph)])
    spin = Rotation.from_rotvec(np.outer(np.deg2rad(roll_deg_per_beat) * tau, [0, 0, 1]))
    pos = spin.apply(local) + np.outer(advance * tau, [0, 0, 1])
    rot = rotation if rotation is not None else Rotation.identity()
    pos = rot.apply(pos) * scale_um + np.asarray(offset, float)
    pos = pos + rng.normal(0.0, noise_um, pos.shape) if noise_um > 0 else pos
    head = rot * spin  # head frame turning with the path
    df = pd.DataFrame({"track_id": track_id, "t": t, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]})
    return pd.concat([df, rotation_columns(head)], axis=1)


#: One parameter set per mode: (roll deg/beat, advance L/beat, average-path radius L, wiggle).
MODE_EXAMPLES: dict[str, dict[str, Any]] = {
    "SR": dict(roll_deg_per_beat=0.0, advance=0.10, radius=0.0, wiggle=(0.05, 0.0, 0.0)),
    "CR": dict(roll_deg_per_beat=8.0, advance=0.0, radius=0.6, wiggle=(0.05, 0.0, 0.0)),
    "HR": dict(roll_deg_per_beat=8.0, advance=0.05, radius=0.6, wiggle=(0.05, 0.0, 0.01)),
    "TR": dict(roll_deg_per_beat=5.0, advance=0.10, radius=0.0, wiggle=(0.05, 0.0, 0.0)),
    "SS": dict(roll_deg_per_beat=60.0, advance=0.10, radius=0.0, wiggle=(0.05, 0.0, 0.0)),
    "HL": dict(roll_deg_per_beat=10.0, advance=0.02, radius=0.5, wiggle=(0.05, 0.04, 0.0)),
}


def mode_example_tracks(beats: float = 30.0, fps: float = 100.0, beat_hz: float = 10.0, noise_um: float = 0.0,
                        seed=0) -> Tracks:
    """One analytic track per mode (track_id = mode), randomly oriented, as :class:`Tracks`."""
    rng = np.random.default_rng(seed)
    frames = [screw_track(**par, beats=beats, fps=fps, beat_hz=beat_hz, noise_um=noise_um,
                          rotation=Rotation.random(rng=rng), offset=rng.uniform(-100, 100, 3),
                          track_id=mode, seed=rng.integers(2**31))
              for mode, par in MODE_EXAMPLES.items()]
    return Tracks(pd.concat(frames, ignore_index=True),
                  {"fps": fps, "beat_frequency_hz": beat_hz, "flagellum_length_um": 45.0,
                   "units": {"length": "um", "time": "s"}})


class AnalyticSwimmer:
    """A :func:`screw_track` swimmer with the two methods of ``sim.Simulation`` the training
    library uses (``exact`` and ``track_table``), so analytic paths can join the library.

    Parameters are those of :func:`screw_track` (lengths in flagellum lengths).
    """

    def __init__(self, roll_deg_per_beat: float, advance: float, radius: float, wiggle=(0.05, 0.0, 0.0)):
        self.params: dict[str, Any] = dict(roll_deg_per_beat=float(roll_deg_per_beat), advance=float(advance), radius=float(radius),
                           wiggle=tuple(float(w) for w in wiggle))
        roll = abs(self.params["roll_deg_per_beat"])
        self.exact = {"roll_per_beat_deg": roll, "dT_rot_beats": 360.0 / roll if roll > 0 else np.inf}

    def track_table(self, beats=None, samples_per_beat=None, *, fps=None, duration_s=None, length_um=None,
                    beat_hz=None, track_id="analytic", R0=None, x0=None, noise_pos=0.0, seed=None):
        """Canonical table + sidecar, like ``sim.Simulation.track_table`` (dimensionless without
        ``length_um``/``beat_hz``: lengths in L, time in beats)."""
        dimensional = fps is not None
        if dimensional:
            rate, hz, n_beats, scale = fps, beat_hz, duration_s * beat_hz, (length_um or 1.0)
        else:
            rate, hz, n_beats, scale = float(samples_per_beat), 1.0, float(beats), 1.0
        df = screw_track(**self.params, beats=n_beats, fps=rate, beat_hz=hz, scale_um=scale, noise_um=noise_pos,
                         rotation=R0, offset=np.zeros(3) if x0 is None else x0, track_id=track_id, seed=seed)
        units = {"length": "um" if length_um else "L", "time": "s" if dimensional else "beat"}
        meta = {"units": units, "fps": rate, "beat_frequency_hz": hz if dimensional else None,
                "flagellum_length_um": length_um, "source_format": "analytic"}
        return df, {k: v for k, v in meta.items() if v is not None}
