"""Accuracy of asymmetry inference on held-out noisy synthetic tracks (parameters off the LUT grid).

For xyz-model cells (k = 2 pi) with random off-grid parameters -- symmetric (B = 0) and
asymmetric (B in (0.03, 0.5)), alpha log-uniform in [0.03, 1] (``--alpha-range``) -- the script simulates each cell
once, then makes noisy dimensional tracks (45 um, 10 Hz beat, 50 fps, 0.3 um position noise,
random orientation) at several orientation-noise levels and durations, runs the same pipeline as
`spermtrack infer-asymmetry` (spermtrack.observables.estimate, then spermtrack.lut.infer with the
bundled LUT, family xyz-k2pi) and reports

* noise-free check: the exact simulated psi/dT_rot of the held-out cells, inferred directly:
  max |B error| and max relative alpha error;
* detection: ROC AUC of the likelihood-ratio statistic (2 dlnL against B = 0) for symmetric cells
  versus asymmetric cells in bins of B, and the rates of the verdicts;
* estimation: median and 90th-percentile |B_hat - B|, median |alpha_hat/alpha - 1|.

Run from the repository root:  python examples/accuracy_inference.py [--quick] [--csv results.csv]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd
from sklearn.metrics import roc_auc_score

from spermtrack import lut
from spermtrack.lut.point import flatten_exact
from spermtrack.lut.synthetic import simulate, simulate_cells
from spermtrack.observables import estimate

B_BINS = [(0.03, 0.1), (0.1, 0.2), (0.2, 0.5)]


def held_out_cells(n_sym: int, n_asym: int, table: lut.LUT, rng, alpha_range=(0.03, 1.0)) -> list[dict]:
    """Random cells whose parameters are not LUT grid nodes (nudged off when within 3 % / 0.004)."""
    g = table.grid("xyz-k2pi")
    cells = []
    for i in range(n_sym + n_asym):
        alpha = 10 ** rng.uniform(*np.log10(alpha_range))
        if np.min(np.abs(np.log(g.alpha / alpha))) < 0.03:
            alpha *= 0.93
        B = 0.0 if i < n_sym else rng.uniform(0.03, 0.5)
        if B > 0 and np.min(np.abs(g.B - B)) < 0.004:
            B -= 0.008
        cells.append(dict(track_id=f"c{i:03d}", model="xyz", k=2 * np.pi, asymmetry=B, out_of_plane=alpha))
    return cells


def markdown(df: pd.DataFrame) -> str:
    """A GitHub-markdown table (3 significant digits)."""
    fmt = [[f"{v:.3g}" if isinstance(v, float) else str(v) for v in r] for r in df.itertuples(index=False)]
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in fmt])


def noise_free(cells, sims, table) -> pd.DataFrame:
    rows = []
    for c, s in zip(cells, sims):
        ex = flatten_exact(s.exact)
        rows.append({"track_id": c["track_id"], "status": "ok", "orientation": "full", "beat_frequency_source": "meta",
                     **{f"psi{i}_deg": ex[f"psi{i}_deg"] for i in (1, 2, 3)},
                     **{f"psi{i}_deg_se": 0.0 for i in (1, 2, 3)},
                     "dT_rot_beats": ex["dT_rot_beats"], "dT_rot_beats_se": 0.0})
    res = lut.infer(pd.DataFrame(rows), table, models="xyz-k2pi", xi1_sign="known")
    truth = pd.DataFrame(cells)
    res = res.merge(truth[["track_id", "asymmetry", "out_of_plane"]].rename(
        columns={"asymmetry": "B_true", "out_of_plane": "alpha_true"}), on="track_id")
    return res


def main(argv=None) -> pd.DataFrame:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer cells and conditions (a minute)")
    ap.add_argument("--csv", help="write the per-condition table here")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--alpha-range", type=float, nargs=2, default=(0.03, 1.0), metavar=("MIN", "MAX"),
                    help="range of the held-out alpha (log-uniform; default 0.03 1)")
    ap.add_argument("--model-sigma", type=float, default=None, help="model-error floor on psi, deg (infer's default)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    table = lut.load()
    n_sym, n_asym = (12, 18) if args.quick else (30, 45)
    sigmas = [3.0] if args.quick else [1.0, 3.0, 5.0]
    durations = [10.0] if args.quick else [5.0, 10.0, 20.0]
    reps = 2
    cells = held_out_cells(n_sym, n_asym, table, rng, tuple(args.alpha_range))
    t0 = time.perf_counter()
    sims = simulate(cells)
    print(f"simulated {len(cells)} held-out cells in {time.perf_counter() - t0:.1f} s")

    nf = noise_free(cells, sims, table)
    errB = (nf.asymmetry - nf.B_true).abs()
    errA = (nf.out_of_plane / nf.alpha_true - 1).abs()
    print(f"noise-free exact observables: max |B err| = {errB.max():.4f}, median {errB.median():.4f}; "
          f"max |alpha rel err| = {errA.max():.3f}, median {errA.median():.4f} ({len(nf)} cells)")

    rows = []
    t_inf = 0.0
    n_inf = 0
    for sigma in sigmas:
        for dur in durations:
            parts = []
            for rep in range(reps):
                tr = simulate_cells(cells, fps=50.0, duration_s=dur, beat_hz=10.0, noise_pos_um=0.3,
                                    noise_orient_deg=sigma, seed=1000 * rep + int(10 * sigma + dur),
                                    simulations=sims)
                obs = estimate(tr)
                t1 = time.perf_counter()
                kw = {} if args.model_sigma is None else {"model_sigma_deg": args.model_sigma}
                res = lut.infer(obs, table, models="xyz-k2pi", **kw)
                t_inf += time.perf_counter() - t1
                n_inf += len(obs)
                parts.append(res.assign(rep=rep))
            res = pd.concat(parts, ignore_index=True)
            truth = pd.DataFrame(cells)[["track_id", "asymmetry", "out_of_plane"]].rename(
                columns={"asymmetry": "B_true", "out_of_plane": "alpha_true"})
            res = res.merge(truth, on="track_id")
            decided = res.lr_symmetric.notna()
            score = res.lr_symmetric.fillna(0.0)
            sym = res.B_true == 0
            row = {"sigma_orient_deg": sigma, "duration_s": dur, "n_tracks": len(res),
                   "analysed": decided.mean()}
            for lo, hi in B_BINS:
                sel = sym | ((res.B_true >= lo) & (res.B_true < hi))
                row[f"AUC_B{lo:g}-{hi:g}"] = roc_auc_score(~sym[sel], score[sel])
            row["AUC_B>=0.1"] = roc_auc_score(~sym[sym | (res.B_true >= 0.1)], score[sym | (res.B_true >= 0.1)])
            row["false_asym_rate"] = (res.verdict[sym] == "asymmetric").mean()
            row["sym_called_sym"] = (res.verdict[sym] == "symmetric").mean()
            big = res.B_true >= 0.1
            row["asym_called_asym_B>=0.1"] = (res.verdict[big] == "asymmetric").mean()
            e = (res.asymmetry - res.B_true).abs()[decided]
            row["B_err_median"] = e.median()
            row["B_err_p90"] = e.quantile(0.9)
            cover = ((res.asymmetry_lo <= res.B_true) & (res.B_true <= res.asymmetry_hi))[decided]
            row["B_interval_coverage"] = cover.mean()
            row["alpha_relerr_median"] = (res.out_of_plane / res.alpha_true - 1).abs()[decided].median()
            rows.append(row)
            print(f"sigma {sigma:g} deg, {dur:g} s: AUC(B>=0.1) = {row['AUC_B>=0.1']:.3f}, "
                  f"median |B err| = {row['B_err_median']:.3f}")
    out = pd.DataFrame(rows)
    print(f"\ninference time: {1e3 * t_inf / max(n_inf, 1):.2f} ms per track (one family)\n")
    print(markdown(out))
    if args.csv:
        out.to_csv(args.csv, index=False)
    return out


if __name__ == "__main__":
    main()
