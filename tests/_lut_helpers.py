"""Shared helpers for the LUT tests: an analytic stand-in for the simulator.

:func:`standin_point` has the output keys of ``sim.simulate(...).exact`` and is a smooth,
invertible function of (asymmetry, out-of-plane), so the build driver and the inference
mathematics are tested without the (slow) simulator.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd


def standin_exact(model: str, k: float, a: float, o: float) -> dict:
    """Analytic exact observables (deg, beats, L) of a family at asymmetry a, out-of-plane o."""
    if model == "kappa":
        a, o = a * 0.5 / 0.6, o / 20.0
    s = k / (2 * math.pi)
    psi1 = 90.0 - 70.0 * a * (1.0 - 0.3 * o) * s
    psi2 = 90.0 + 15.0 * a * o
    psi3 = 4.0 + 45.0 * o / (o + 0.08) + 5.0 * a
    dT_rot = (1.0 + a) / (0.02 + 0.9 * o) / s
    return {"psi1_deg": psi1, "psi2_deg": psi2, "psi3_deg": psi3, "dT_rot_beats": dT_rot,
            "dT_tra_beats": dT_rot * 1.1, "gamma_deg": 3.0 * a, "progressive_speed": 0.1 * (1 - 0.2 * a),
            "helix_radius": 0.02 + 0.05 * a, "average_path_radius": 0.04 * a, "wiggle_amplitude": 0.02,
            "pitch": 0.1 * dT_rot, "kappa_swim": 0.0, "roll_per_beat_deg": 360.0 / dT_rot, "rotates": True,
            "U_b_mean": [0.0, 0.0, -0.1], "Omega_b_mean": [0.0, 0.0, 0.01 * o]}


def standin_point(point: dict, settings: dict) -> dict:
    """Stand-in point function (same interface as spermtrack.lut.point.simulate_point)."""
    from spermtrack.lut.point import flatten_exact

    fail = settings.get("fail_at") or []
    if [point["family"], point["i_asym"], point["i_oop"]] in fail:
        raise RuntimeError("stand-in failure for the test")
    out = flatten_exact(standin_exact(point["model"], point["k"], point["asymmetry"], point["out_of_plane"]))
    out["_provenance"] = {"head": {"a1": 1.6 / 45, "a2": 1.0 / 45, "a3": 2.0 / 45},
                          "discretisation": {"eps": 0.25 / 45}, "eps": 0.25 / 45, "n_phases": 16, "casa": False}
    return out


def synthetic_observables(params, model="xyz", k=2 * math.pi, se=(1.0, 1.0, 1.0), rng=None,
                          dT_rot=True, flip=False) -> pd.DataFrame:
    """Observables table (spermtrack.observables.estimate columns) for (a, o) pairs, optionally noisy."""
    rows = []
    for i, (a, o) in enumerate(params):
        ex = standin_exact(model, k, a, o)
        psi = np.array([ex["psi1_deg"], ex["psi2_deg"], ex["psi3_deg"]])
        if rng is not None:
            psi = psi + rng.normal(0, se)
        if flip:
            psi[:2] = 180 - psi[:2]
        row = {"track_id": f"t{i}", "status": "ok", "orientation": "full", "beat_frequency_source": "meta"
               if dT_rot else "none", "n_rotations": 5.0}
        for j in range(3):
            row[f"psi{j + 1}_deg"] = psi[j]
            row[f"psi{j + 1}_deg_se"] = se[j]
        row.update(cov_psi1_psi2=0.0, cov_psi1_psi3=0.0, cov_psi2_psi3=0.0,
                   dT_rot_beats=ex["dT_rot_beats"] if dT_rot else np.nan,
                   dT_rot_beats_se=0.02 * ex["dT_rot_beats"] if dT_rot else np.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def slow_standin_point(point: dict, settings: dict) -> dict:
    """The stand-in, taking ``settings["sleep_s"]`` per point (to interrupt a build mid-way).

    Each call appends a line to ``settings["call_log"]`` when given, so tests count evaluations.
    """
    import time

    if settings.get("call_log"):
        with open(settings["call_log"], "a") as fh:
            fh.write(f"{point['family']} {point['i_asym']} {point['i_oop']}\n")
    time.sleep(settings.get("sleep_s", 0.05))
    return standin_point(point, settings)
