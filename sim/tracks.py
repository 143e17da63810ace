"""Canonical track tables from a simulation: sampling, units, measurement noise.

The table has the canonical columns ``track_id, t, x, y, z, qw, qx, qy, qz`` (orientation body
-> lab, scalar first, sign-continuous along the track) and a sidecar dict for
``<file>.meta.json``. ``sim`` imports nothing from spermtrack: wrap the pair in
``spermtrack.Tracks(df, meta)`` to analyse or write it.

Units
-----
* dimensionless (default): lengths in flagellum lengths (``units.length = "L"``), time in beats
  (``units.time = "beat"``), ``fps`` = samples per beat;
* ``length_um`` given: lengths in micrometres; ``beat_hz`` given: time in seconds and ``fps`` in
  frames per second. The phase of sample at time t [s] is ``2 pi beat_hz t``.

Measurement noise
-----------------
* ``noise_pos``: independent Gaussian noise of standard deviation ``noise_pos`` on each of x, y,
  z, in the table's length unit (um when ``length_um`` is given);
* ``noise_orient_deg`` = sigma: each sample's orientation R is replaced by ``exp([e]x) R``, a
  random lab-frame rotation with rotation vector e ~ N(0, sigma^2 I_3) (sigma in radians per
  component). The perturbation angle |e| is Maxwell distributed: RMS angle sqrt(3) sigma, mean
  angle 2 sqrt(2/pi) sigma ~ 1.596 sigma; the angle between a noisy and the true head axis has
  RMS sqrt(2) sigma (for small sigma).
Noise is drawn from ``numpy.random.default_rng(seed)``: the same seed gives the same table.
The exact (noise-free) observables stay in ``meta["simulation"]["exact"]``.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

TWO_PI = 2.0 * np.pi


def sample_times(beats: float | None = None, samples_per_beat: float | None = None,
                 fps: float | None = None, duration_s: float | None = None,
                 beat_hz: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Sample times in the table's time unit, their beat phases [rad], and the sampling rate.

    Either ``beats`` and ``samples_per_beat`` (times from 0 to ``beats`` beats inclusive) or
    ``fps`` and ``duration_s`` (needs ``beat_hz``; times from 0 to ``duration_s`` s). Returns
    ``(t, phase, rate)`` with ``t`` in s when ``beat_hz`` is given (else in beats) and ``rate``
    in samples per that unit.
    """
    dimensional = fps is not None or duration_s is not None
    if dimensional:
        if beats is not None or samples_per_beat is not None:
            raise ValueError("give either beats/samples_per_beat or fps/duration_s, not both")
        if fps is None or duration_s is None:
            raise ValueError("fps and duration_s go together")
        if beat_hz is None:
            raise ValueError("fps/duration_s are in seconds: give beat_hz (the beat frequency, Hz)")
        if fps <= 0 or duration_s <= 0:
            raise ValueError(f"fps and duration_s must be > 0, got {fps}, {duration_s}")
        n = int(math.floor(duration_s * fps + 1e-9)) + 1
        t = np.arange(n) / fps
        return t, TWO_PI * beat_hz * t, float(fps)
    beats = 10.0 if beats is None else float(beats)
    spb = 50.0 if samples_per_beat is None else float(samples_per_beat)
    if beats <= 0 or spb <= 0:
        raise ValueError(f"beats and samples_per_beat must be > 0, got {beats}, {spb}")
    n = int(round(beats * spb)) + 1
    t_beats = np.arange(n) / spb
    if beat_hz is not None:
        return t_beats / beat_hz, TWO_PI * t_beats, spb * beat_hz
    return t_beats, TWO_PI * t_beats, spb


def track_positions(simulation, fps: float, duration_s: float, beat_hz: float,
                    length_um: float | None = None, R0: Rotation | None = None,
                    x0=None) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [s] and noise-free head positions (n, 3) of :func:`track_table` (the same
    numbers as its ``t`` and ``x, y, z`` columns) without the table, orientations or sidecar:
    what a lookup-table point's CASA columns need.  Parameters as :func:`track_table`."""
    t, phase, _ = sample_times(fps=fps, duration_s=duration_s, beat_hz=beat_hz)
    R0, scale, x0 = _placement(R0, length_um, x0)
    return t, x0 + scale * R0.apply(simulation.positions(phase))


def _placement(R0: Rotation | None, length_um: float | None, x0) -> tuple[Rotation, float, np.ndarray]:
    """Initial orientation, length scale [um per L] and start point of a lab track (defaults: identity, 1, 0)."""
    R0 = Rotation.identity() if R0 is None else R0
    if R0.single is False:
        raise ValueError("R0 must be a single rotation")
    scale = float(length_um) if length_um is not None else 1.0
    return R0, scale, np.zeros(3) if x0 is None else np.asarray(x0, float).reshape(3)


def orientation_noise(rot: Rotation, sigma_deg: float, rng: np.random.Generator) -> Rotation:
    """Multiply each orientation by ``exp([e]x)``, e ~ N(0, sigma^2 I_3) (lab frame; see module)."""
    if sigma_deg <= 0:
        return rot
    e = rng.normal(0.0, np.radians(sigma_deg), size=(len(rot), 3))
    return Rotation.from_rotvec(e) * rot


def _continuous_quat(rot: Rotation) -> np.ndarray:
    """Scalar-first quaternions with consecutive samples on the same hemisphere."""
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    if len(q) > 1:
        flips = np.concatenate([[False], np.einsum("ij,ij->i", q[1:], q[:-1]) < 0])
        q = q * np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)[:, None]
    return q


def _exact_in_track_units(exact: dict, scale: float, beat_hz: float | None, R0: Rotation,
                          x0: np.ndarray) -> dict:
    """Exact observables in the table's units, with the axis in the table's lab frame."""
    out = {}
    for key in ("psi1_deg", "psi2_deg", "psi3_deg", "gamma_deg", "roll_per_beat_deg", "rotates"):
        out[key] = exact[key]
    for key in ("helix_radius", "average_path_radius", "wiggle_amplitude", "pitch"):
        out[key] = exact[key] * scale
    out["kappa_swim"] = exact["kappa_swim"] / scale
    if "path_torsion" in exact:
        out["path_torsion"] = exact["path_torsion"] / scale
    per = beat_hz if beat_hz is not None else 1.0
    out["progressive_speed"] = exact["progressive_speed"] * scale * per  # length unit / time unit
    for key in ("dT_rot", "dT_tra"):
        out[f"{key}_beats"] = exact[f"{key}_beats"]
        out[f"{key}_s"] = exact[f"{key}_beats"] / beat_hz if beat_hz is not None else math.nan
    out["precession_axis"] = R0.apply(np.asarray(exact["precession_axis"])).tolist()
    out["axis_point"] = (x0 + scale * R0.apply(np.asarray(exact["axis_point"]))).tolist()
    return out


def track_table(simulation, beats: float | None = None, samples_per_beat: float | None = None,
                fps: float | None = None, duration_s: float | None = None,
                length_um: float | None = None, beat_hz: float | None = None, track_id: str = "sim",
                R0: Rotation | None = None, x0=None, noise_pos: float = 0.0,
                noise_orient_deg: float = 0.0, seed: int | None = None) -> tuple[pd.DataFrame, dict]:
    """Sample a :class:`sim.Simulation` as a canonical track table with its sidecar.

    Parameters
    ----------
    simulation : Simulation
    beats, samples_per_beat : float
        Duration in beats and sampling rate in samples per beat (defaults 10 and 50).
    fps, duration_s : float
        Dimensional alternative: frames per second and duration in s (needs ``beat_hz``).
    length_um : float, optional
        Flagellum length in um: lengths in um (else in flagellum lengths L).
    beat_hz : float, optional
        Beat frequency in Hz: time in s (else in beats).
    track_id : str
    R0 : Rotation, optional
        Initial orientation (body -> lab) at t = 0; the whole trajectory is rotated by it.
    x0 : array_like (3,), optional
        Initial head-centre position, in the table's length unit.
    noise_pos : float
        Gaussian position noise, standard deviation per coordinate, in the table's length unit.
    noise_orient_deg : float
        Orientation noise sigma [deg] per rotation-vector component (RMS angle sqrt(3) sigma).
    seed : int, optional
        Seed of the noise generator.

    Returns
    -------
    df : pandas.DataFrame
        ``track_id, t, x, y, z, qw, qx, qy, qz``.
    meta : dict
        Sidecar: ``units, fps, beat_frequency_hz, flagellum_length_um, source_format,
        simulation`` with ``simulation["exact"]`` (dimensionless, R0 = identity frame) and
        ``simulation["exact_track_units"]`` (in the table's units and lab frame), the noise
        model, R0 and x0.
    """
    if noise_pos < 0 or noise_orient_deg < 0:
        raise ValueError(f"noise levels must be >= 0, got noise_pos={noise_pos}, "
                         f"noise_orient_deg={noise_orient_deg}")
    if length_um is not None and length_um <= 0:
        raise ValueError(f"length_um must be > 0, got {length_um}")
    if beat_hz is not None and beat_hz <= 0:
        raise ValueError(f"beat_hz must be > 0, got {beat_hz}")
    t, phase, rate = sample_times(beats, samples_per_beat, fps, duration_s, beat_hz)
    R0, scale, x0 = _placement(R0, length_um, x0)
    pos, rot = simulation.trajectory(phase)
    pos = x0 + scale * R0.apply(pos)
    rot = R0 * rot
    rng = np.random.default_rng(seed)
    if noise_pos > 0:
        pos = pos + rng.normal(0.0, noise_pos, size=pos.shape)
    rot = orientation_noise(rot, noise_orient_deg, rng)
    q = _continuous_quat(rot)

    df = pd.DataFrame({"track_id": pd.array([str(track_id)] * len(t), dtype="string"), "t": t,
                       "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
                       "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})
    sim_meta = simulation.metadata()
    sim_meta["exact_track_units"] = _exact_in_track_units(simulation.exact, scale, beat_hz, R0, x0)
    sim_meta["initial_orientation_quat"] = R0.as_quat()[[3, 0, 1, 2]].tolist()
    sim_meta["initial_position"] = x0.tolist()
    sim_meta["noise"] = {
        "position_sigma": float(noise_pos),
        "orientation_sigma_deg": float(noise_orient_deg),
        "orientation_rms_angle_deg": float(math.sqrt(3.0) * noise_orient_deg),
        "model": "position: N(0, sigma^2) per coordinate; orientation: R <- exp([e]x) R, "
                 "e ~ N(0, sigma^2 I3) (lab frame)",
        "seed": seed,
    }
    meta = {
        "schema_version": "1.0",
        "units": {"length": "um" if length_um is not None else "L",
                  "time": "s" if beat_hz is not None else "beat"},
        "fps": float(rate),
        "beat_frequency_hz": float(beat_hz) if beat_hz is not None else None,
        "flagellum_length_um": float(length_um) if length_um is not None else None,
        "source_format": "simulation",
        "head_axis_convention": "towards_flagellum",
        "simulation": sim_meta,
    }
    return df, meta
