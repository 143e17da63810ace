"""Simulated flagellum centrelines in SpermQ-MF's layout (arc 0 = head centre), with exact truth."""
from __future__ import annotations

import functools

import numpy as np
from scipy.spatial.transform import Rotation

import sim

LENGTH_UM = 45.0


@functools.lru_cache(maxsize=16)
def simulation(model: str = "xyz", **params):
    wf = sim.XYZWaveform(**params) if model == "xyz" else sim.KappaWaveform(**params)
    return sim.simulate(wf)


def sim_centreline(simu, beat_hz: float = 20.0, fps: float = 500.0, duration_s: float = 0.5,
                   arc_step: float = 0.55, length_um: float = LENGTH_UM, noise_um: float = 0.0,
                   R0: Rotation | None = None, seed: int = 0):
    """Lab-frame centreline (F, P, 3) um at arc positions from the head centre, and the truth.

    Arc positions inside the head run from the centre along xi3 to the junction; beyond it the
    flagellum at arclength ``arc - a3``. Returns ``(frames, arc, lab, truth)``; ``truth`` has
    ``R`` (head orientation, Rotation), ``head`` (F, 3), ``beat_hz``, ``roll_hz``, ``exact``.
    """
    n = int(np.floor(duration_s * fps + 1e-9)) + 1
    frames = np.arange(n)
    t = frames / fps
    phase = 2 * np.pi * beat_hz * t
    a3 = float(simu.head.junction[2]) * length_um
    arc = np.arange(0.0, a3 + length_um + 1e-9, arc_step)
    x, R = simu.trajectory(phase)
    R0 = Rotation.identity() if R0 is None else R0
    R = R0 * R
    head = length_um * R0.apply(x)
    sfl = np.clip((arc - a3) / length_um, 0.0, 1.0)
    inside = arc < a3
    lab = np.empty((n, len(arc), 3))
    for i, ph in enumerate(phase):
        body = np.asarray(simu.waveform.centreline(sfl, ph % (2 * np.pi)), float) * length_um
        body[:, 2] += a3
        body[inside] = np.column_stack([np.zeros(inside.sum()), np.zeros(inside.sum()), arc[inside]])
        lab[i] = head[i] + R[i].apply(body)
    if noise_um:
        lab = lab + np.random.default_rng(seed).normal(0, noise_um, lab.shape)
    ex = simu.exact
    truth = {"R": R, "head": head, "beat_hz": beat_hz, "roll_hz": ex["roll_per_beat_deg"] / 360 * beat_hz,
             "exact": ex, "a3_um": a3, "params": simu.waveform.params()}
    return frames, arc, lab, truth
