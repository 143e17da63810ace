"""Simulation-based calibration of the observables and the asymmetry inference.

Held-out simulated cells (random parameters off the table grid, random start orientation)
are simulated once each (:func:`spermtrack.lut.synthetic.simulate`); many noisy tracks are
then made from every simulation at random frame rates, noise levels and durations, run
through :func:`spermtrack.observables.estimate` and :func:`spermtrack.lut.infer`, and
compared with the simulator's exact values. :func:`coverage_table`, :func:`test_table` and
:func:`z_spread_table` summarise the records; :func:`error_model_records` feeds
:func:`spermtrack.observables.error_model.fit_error_model`. ``examples/calibration.py`` is the
command-line front end.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .store import LUT
from .synthetic import simulate_cells, truth_table

PSI = ["psi1_deg", "psi2_deg", "psi3_deg"]
SPB_BANDS = [3, 5, 8, 12, 20.001]
FAMILY_OF = {"xyz": "xyz-k2pi", "kappa": "kappa"}


def held_out_cells(n: int, rng: np.random.Generator, table: LUT, p_symmetric: float = 0.5,
                   models=("xyz", "kappa")) -> list[dict]:
    """``n`` random cells (alternating ``models``), asymmetry 0 with probability ``p_symmetric``.

    Parameters are drawn uniformly (asymmetry) and log-uniformly (out-of-plane) inside the
    table's range, away from its edges, and nudged off grid nodes.
    """
    cells = []
    for i in range(n):
        model = models[i % len(models)]
        g = table.grid(FAMILY_OF[model])
        a_max = g.asymmetry[-1]
        lo = np.log10(g.out_of_plane)
        o = 10 ** rng.uniform(lo[0] + 0.4 * (lo[-1] - lo[0]), lo[-1] - 0.05 * (lo[-1] - lo[0]))
        if np.min(np.abs(np.log(g.out_of_plane / o))) < 0.03:
            o *= 0.93
        a = 0.0 if rng.random() < p_symmetric else rng.uniform(0.05, 0.9) * a_max
        if a > 0 and np.min(np.abs(g.asymmetry - a)) < 0.01 * a_max:
            a += 0.02 * a_max
        cells.append(dict(track_id=f"c{i:03d}", model=model, k=2 * np.pi, asymmetry=float(a), out_of_plane=float(o)))
    return cells


def random_conditions(n: int, rng: np.random.Generator, spb=(3.0, 20.0), sigma_deg=(1.0, 5.0),
                      duration_s=(2.0, 20.0), beat_hz=(10.0, 25.0), noise_pos_um: float = 0.2) -> pd.DataFrame:
    """``n`` recording conditions: samples per beat log-uniform, noise, duration (log-uniform), beat."""
    lspb, ldur = np.log(np.asarray(spb, float)), np.log(np.asarray(duration_s, float))
    return pd.DataFrame({"spb": np.exp(rng.uniform(lspb[0], lspb[1], n)),
                         "sigma_deg": rng.uniform(sigma_deg[0], sigma_deg[1], n),
                         "duration_s": np.exp(rng.uniform(ldur[0], ldur[1], n)),
                         "beat_hz": rng.uniform(beat_hz[0], beat_hz[1], n), "noise_pos_um": noise_pos_um,
                         "seed": rng.integers(0, 2**31, n)})


def run(cells: list[dict], sims: list, conditions: pd.DataFrame, table: LUT, n_boot: int = 200,
        infer: bool = True, orientation: str = "full", calibrated: bool = True, **infer_kw) -> pd.DataFrame:
    """Estimate and infer every cell under every condition; one record per track.

    ``orientation="e3"`` keeps only the head axis; ``calibrated=False`` gives the raw bootstrap
    errors (to fit the error model). Columns: the condition, the truth
    (``model``, ``asymmetry_true``, ``out_of_plane_true``, ``exact_*``), the estimates
    (``psi*``, ``_se``, ``_lo``, ``_hi``, ``dT_rot_beats(_se)``, ``status``) and, with
    ``infer``, the inference of the cell's own family (``asymmetry``, ``_lo``, ``_hi``,
    ``out_of_plane``, ``_lo``, ``_hi``, ``p_symmetric``, ``verdict``).
    """
    from ..observables import estimate
    from .infer import infer as infer_fn

    out = []
    for c in conditions.to_dict(orient="records"):
        tr = simulate_cells(cells, fps=float(c["spb"]) * float(c["beat_hz"]), duration_s=float(c["duration_s"]),
                            beat_hz=float(c["beat_hz"]), noise_pos_um=float(c["noise_pos_um"]),
                            noise_orient_deg=float(c["sigma_deg"]), seed=int(c["seed"]), simulations=sims)
        if orientation == "e3":
            from ..orientation import rotations_from_quaternions

            d = tr.data
            e3 = rotations_from_quaternions(d[["qw", "qx", "qy", "qz"]].to_numpy()).as_matrix()[:, :, 2]
            d = d.drop(columns=["qw", "qx", "qy", "qz"]).assign(e3x=e3[:, 0], e3y=e3[:, 1], e3z=e3[:, 2])
            tr = type(tr)(d, tr.meta)
        obs = estimate(tr, n_boot=n_boot, calibrated=calibrated)
        truth = truth_table(tr).set_index("track_id").loc[obs.track_id].reset_index()
        rec = pd.concat([obs.reset_index(drop=True), truth.drop(columns=["track_id"])], axis=1)
        for k, v in c.items():
            rec[k] = v
        if infer:
            parts = []
            for model, fam in FAMILY_OF.items():
                sel = rec[rec.model == model]
                if len(sel):
                    r = infer_fn(sel[obs.columns], table, models=fam, **infer_kw)
                    parts.append(r.set_index("track_id")[["asymmetry", "asymmetry_lo", "asymmetry_hi", "out_of_plane",
                                                          "out_of_plane_lo", "out_of_plane_hi", "p_symmetric",
                                                          "lr_symmetric", "verdict", "lut_status"]])
            rec = rec.join(pd.concat(parts), on="track_id")
        out.append(rec)
    return pd.concat(out, ignore_index=True)


def _band(spb: pd.Series) -> pd.Series:
    return pd.cut(spb, SPB_BANDS, right=False, labels=[f"{a:g}-{b:.0f}" for a, b in zip(SPB_BANDS[:-1], SPB_BANDS[1:])])


def coverage_table(rec: pd.DataFrame) -> pd.DataFrame:
    """Coverage of the intervals of psi1..3 (observables) and of the asymmetry (inference) per samples-per-beat band."""
    rows = []
    for band, g in rec.groupby(_band(rec.spb), sort=True, observed=True):
        row = {"samples/beat": band, "tracks": len(g)}
        for k in PSI:
            ok = g[k + "_lo"].notna()
            row[k[:4]] = float(((g[k + "_lo"] <= g["exact_" + k]) & (g["exact_" + k] <= g[k + "_hi"]))[ok].mean())
        if "asymmetry_lo" in g:
            for model, name in (("xyz", "B"), ("kappa", "kappa0")):
                s = g[(g.model == model) & g.asymmetry_lo.notna()]
                row[name] = float(((s.asymmetry_lo - 1e-9 <= s.asymmetry_true)
                                   & (s.asymmetry_true <= s.asymmetry_hi + 1e-9)).mean()) if len(s) else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def test_table(rec: pd.DataFrame, alpha: float = 0.01, b_power: float = 0.1) -> pd.DataFrame:
    """False-positive rate of "asymmetric" at asymmetry 0 (with its binomial standard error ``SE``) and power
    at asymmetry >= ``b_power`` (B) per band."""
    rows = []
    for band, g in rec.groupby(_band(rec.spb), sort=True, observed=True):
        sym = g[g.asymmetry_true == 0]
        asy = g[(g.model == "xyz") & (g.asymmetry_true >= b_power)]
        fp = float((sym.p_symmetric < alpha).mean()) if len(sym) else np.nan
        rows.append({"samples/beat": band, "symmetric tracks": len(sym), "false-positive rate": fp,
                     "SE": float(np.sqrt(fp * (1 - fp) / len(sym))) if len(sym) else np.nan,
                     f"B >= {b_power:g} tracks": len(asy),
                     "power": float((asy.p_symmetric < alpha).mean()) if len(asy) else np.nan})
    return pd.DataFrame(rows)


def z_spread_table(rec: pd.DataFrame) -> pd.DataFrame:
    """Spread (RMS) of the calibrated z-scores ``(estimate - exact) / se`` of psi1..3 and the rotation rate,
    per candidate covariate of the error model (cell type, track duration in beats, orientation
    noise, roll per beat); 1 where the standard errors are right. ``|z| >= 10`` (gross failures) is
    left out of the spread and counted in ``gross``.
    """
    z = {k[:4]: (rec[k] - rec["exact_" + k]) / rec[k + "_se"] for k in PSI}
    with np.errstate(divide="ignore", invalid="ignore"):
        z["rate"] = (rec.exact_dT_rot_beats / rec.dT_rot_beats - 1) / (rec.dT_rot_beats_se / rec.dT_rot_beats)
    beats = rec.duration * rec.beat_frequency_hz
    roll = (360.0 / rec.exact_dT_rot_beats).abs()
    cell = rec.model + np.where(rec.asymmetry_true == 0, " symmetric", " asymmetric")
    groups = {"cell": cell, "beats": pd.cut(beats, [0, 60, 120, 250, np.inf], labels=["<60", "60-120", "120-250", ">250"]),
              "sigma deg": pd.cut(rec.sigma_deg, [0, 2, 3, 4, np.inf], labels=["1-2", "2-3", "3-4", "4-5"]),
              "roll deg/beat": pd.cut(roll, [0, 30, 90, 180, 360], labels=["<30", "30-90", "90-180", "180-360"])}
    rows = []
    for cov, key in groups.items():
        for val, idx in rec.groupby(key, observed=True, sort=True).groups.items():
            row = {"covariate": cov, "value": str(val), "tracks": len(idx)}
            for name, zz in z.items():
                v = zz.loc[idx].replace([np.inf, -np.inf], np.nan).dropna()
                row[name] = float(np.sqrt(np.mean(v[v.abs() < 10] ** 2))) if len(v) else np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def error_model_records(rec: pd.DataFrame, noise_free: bool) -> pd.DataFrame:
    """Long records (``obs``, ``spb``, ``err``, ``se``, ``beats``, ``noise_free``) for ``fit_error_model``."""
    parts = []
    for k in PSI:
        parts.append(pd.DataFrame({"obs": k, "spb": rec.spb, "err": rec[k] - rec["exact_" + k], "se": rec[k + "_se"]}))
    with np.errstate(divide="ignore", invalid="ignore"):
        rate, rate_x = 1 / rec.dT_rot_beats, 1 / rec.exact_dT_rot_beats
        parts.append(pd.DataFrame({"obs": "rot_rate", "spb": rec.spb, "err": (rate - rate_x) / rate_x,
                                   "se": rec.dT_rot_beats_se / rec.dT_rot_beats}))
    out = pd.concat(parts, ignore_index=True)
    out["beats"] = np.tile((rec.duration * rec.beat_frequency_hz).to_numpy(), len(parts))
    out["noise_free"] = noise_free
    return out
