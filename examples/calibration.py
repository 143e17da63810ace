"""Simulation-based calibration of psi, the rotation period and the asymmetry test.

Held-out simulated cells (xyz-model k = 2 pi and kappa-model, half of them symmetric, random
parameters off the table grid, random start orientation) are simulated once each; noisy tracks
are made from every simulation at random recording conditions -- 3 to 20 samples per beat,
orientation noise 1-5 deg, 2-20 s, beat 10-25 Hz, 0.2 um position noise -- and run through
``spermtrack.observables.estimate`` and ``spermtrack.lut.infer`` (bundled table, the cell's own
family). The script prints

* coverage of the 90 % intervals of psi1..psi3, B and kappa0 per samples-per-beat band;
* the false-positive rate of "asymmetric" at asymmetry 0 (alpha = 0.01) and the power at B >= 0.1;
* the noise-free check: |psi error| at 3.5, 4.5 and 6.4 samples per beat;
* the spread of the z-scores (error / standard error) per candidate covariate of the error model
  (cell type, duration, noise, roll per beat);

and writes a figure (coverage per band, and the p-values of symmetric cells against the
uniform distribution) to ``--figure``. ``--write-error-model PATH`` instead fits the error model
(noise-free errors and bootstrap scale per samples-per-beat node, from the raw bootstrap) and
stores it as JSON (the package's is ``spermtrack/data/error_model.json``).

Run from the repository root (CPU-heavy; ``--quick`` for a few minutes):
    nice -n 10 python examples/calibration.py --quick
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from spermtrack import lut
from spermtrack.lut import calibrate as cal
from spermtrack.observables.error_model import fit_error_model
from spermtrack.lut.synthetic import simulate

SPB_NODES = [3.0, 3.5, 4.0, 5.0, 6.5, 8.0, 11.0, 15.0, 20.0]
BEATS_NODES = [30.0, 60.0, 120.0, 250.0]


def markdown(df: pd.DataFrame) -> str:
    fmt = [[f"{v:.3g}" if isinstance(v, float) else str(v) for v in r] for r in df.itertuples(index=False)]
    return "\n".join(["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
                     + ["| " + " | ".join(r) + " |" for r in fmt])


def noise_free(cells, sims, table, spbs=tuple(sorted(set(SPB_NODES) | {3.25, 3.5, 4.5, 5.137, 6.4, 9.3, 17.0}))
               ) -> pd.DataFrame:
    cond = pd.DataFrame({"spb": spbs, "sigma_deg": 0.0, "duration_s": 10.0, "beat_hz": 10.0, "noise_pos_um": 0.0,
                         "seed": 1})
    rec = cal.run(cells, sims, cond, table, n_boot=0, infer=False)
    for k in cal.PSI:
        rec["err_" + k[:4]] = rec[k] - rec["exact_" + k]
    return rec


def _max_abs(v: pd.Series) -> float:
    return float(np.nanmax(np.abs(v)))


def figure(rec: pd.DataFrame, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cov = cal.coverage_table(rec)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    x = np.arange(len(cov))
    for k in ("psi1", "psi2", "psi3", "B", "kappa0"):
        if k in cov:
            ax[0].plot(x, cov[k], "o-", label=k)
    ax[0].axhspan(0.85, 0.95, color="0.9")
    ax[0].axhline(0.9, color="k", lw=0.5)
    ax[0].set_xticks(x, cov["samples/beat"], rotation=20)
    ax[0].set_ylim(0.5, 1.0)
    ax[0].set_xlabel("samples per beat")
    ax[0].set_ylabel("coverage of the 90 % interval")
    ax[0].legend(fontsize=8)
    p = np.sort(rec.loc[rec.asymmetry_true == 0, "p_symmetric"].dropna().to_numpy())
    ax[1].plot(np.arange(1, len(p) + 1) / (len(p) + 1), p, ".", ms=3)
    ax[1].plot([0, 1], [0, 1], "k-", lw=0.5)
    ax[1].set_xlabel("uniform quantile")
    ax[1].set_ylabel("p_symmetric of symmetric cells")
    ax[1].set_title("symmetric-beat test: reference distribution")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=40)
    ap.add_argument("--conditions", type=int, default=40)
    ap.add_argument("--quick", action="store_true", help="16 cells x 12 conditions")
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--figure", default="docs/figures/calibration.png")
    ap.add_argument("--csv", help="write the per-track records")
    ap.add_argument("--write-error-model", help="fit the error model and write it (JSON)")
    a = ap.parse_args(argv)
    n_cells, n_cond = (16, 12) if a.quick else (a.cells, a.conditions)
    rng = np.random.default_rng(a.seed)
    table = lut.load()
    t0, c0 = time.time(), time.process_time()
    with threadpool_limits(1):
        cells = cal.held_out_cells(n_cells, rng, table)
        sims = simulate(cells)
        t_sim = time.time() - t0
        nf = noise_free(cells, sims, table)
        cond = cal.random_conditions(n_cond, rng)
        if a.write_error_model:
            raw = cal.run(cells, sims, cond, table, infer=False, calibrated=False)
            recs = pd.concat([cal.error_model_records(nf, True), cal.error_model_records(raw, False)])
            em = fit_error_model(recs, SPB_NODES, meta={"n_cells": n_cells, "n_conditions": n_cond, "seed": a.seed,
                                                        "n_tracks": len(raw), "command": "examples/calibration.py"},
                                 beats_nodes=BEATS_NODES)
            em.save(a.write_error_model)
            print(f"error model ({len(raw)} noisy tracks, {time.time() - t0:.0f} s): {a.write_error_model}")
            return
        rec = cal.run(cells, sims, cond, table)
    wall, cpu = time.time() - t0, time.process_time() - c0
    print(f"{n_cells} cells ({t_sim:.0f} s simulation) x {n_cond} conditions = {len(rec)} tracks, {wall:.0f} s wall, "
          f"{cpu:.0f} s CPU\n")
    print("Noise-free |psi error| [deg], max over cells:\n")
    print(markdown(nf.groupby("spb")[["err_psi1", "err_psi2", "err_psi3"]].agg(_max_abs).reset_index()))
    print("\nCoverage of the 90 % intervals:\n")
    print(markdown(cal.coverage_table(rec)))
    print("\nSymmetric-beat test at alpha = 0.01:\n")
    print(markdown(cal.test_table(rec)))
    sym = rec[rec.asymmetry_true == 0]
    k, n = int((sym.p_symmetric < 0.01).sum()), len(sym)
    if n:
        f = k / n
        print(f"\nPooled false-positive rate {k}/{n} = {f:.4f} (binomial SE {np.sqrt(f * (1 - f) / n):.4f})")
    print("\nSpread of z = (estimate - exact) / se per covariate (1 = standard errors right):\n")
    print(markdown(cal.z_spread_table(rec)))
    sel = rec[(rec.spb >= 5) & (rec.sigma_deg <= 3.5) & (rec.duration_s >= 8)]
    if len(sel):
        print("\nAt >= 5 samples/beat, sigma <= 3.5 deg, >= 8 s:\n")
        print(markdown(cal.test_table(sel.assign(spb=10.0))))
    if a.csv:
        rec.to_csv(a.csv, index=False)
    if a.figure:
        figure(rec, a.figure)
        print(f"\nfigure: {a.figure}")


if __name__ == "__main__":
    main()
