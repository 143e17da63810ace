"""Accuracy of the observables estimators against the simulator's exact values (issue 4).

Noisy synthetic tracks from ``sim`` (xyz-model, k = 2 pi, out-of-plane amplitude alpha = 0.2,
a symmetric beat B = 0 and an asymmetric one B = 0.2; flagellum 45 um, beat 10 Hz), over
orientation noise 0-5 deg (per rotation-vector component, the simulator's noise model),
position noise 0-0.5 um, frame rate 25-500 fps and duration 1-20 rotation periods. One
factor is varied at a time around the reference (3 deg, 0.2 um, 50 fps, 5 rotations); each
cell is ``--tracks`` noise realisations. Prints a Markdown table (error = estimate - exact:
mean and RMS; coverage of the 90 % psi intervals; fraction of tracks with status ok) and
writes every track's result to ``--out`` (CSV).

Run: python examples/accuracy_observables.py [--tracks 100] [--out accuracy_observables.csv]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

import sim
from spermtrack import Tracks
from spermtrack.observables import estimate

REFERENCE = {"noise_orient_deg": 3.0, "noise_pos": 0.2, "fps": 50.0, "rotations": 5.0}
GRID = {"noise_orient_deg": [0.0, 1.0, 3.0, 5.0], "noise_pos": [0.0, 0.2, 0.5], "fps": [25.0, 50.0, 100.0, 500.0],
        "rotations": [1.0, 2.0, 5.0, 20.0]}
BEATS = {"symmetric B=0": 0.0, "asymmetric B=0.2": 0.2}
LENGTH_UM, BEAT_HZ = 45.0, 10.0
QUANTITIES = ["psi1_deg", "psi2_deg", "psi3_deg", "helix_radius", "pitch", "progressive_speed", "dT_rot_s"]


def run_cell(s, exact: dict, setting: dict, n_tracks: int, seed0: int) -> pd.DataFrame:
    duration = setting["rotations"] * exact["dT_rot_s"] + 1.0 / BEAT_HZ
    frames, meta = [], None
    for i in range(n_tracks):
        df, meta = s.track_table(fps=setting["fps"], duration_s=duration, length_um=LENGTH_UM, beat_hz=BEAT_HZ,
                                 noise_pos=setting["noise_pos"], noise_orient_deg=setting["noise_orient_deg"],
                                 seed=seed0 + i, track_id=f"r{i:04d}")
        frames.append(df)
    return estimate(Tracks(pd.concat(frames, ignore_index=True), meta))


def summarize(obs: pd.DataFrame, exact: dict) -> dict:
    ok = obs["status"] == "ok"
    row = {"ok": ok.mean()}
    for q in QUANTITIES:
        err = (obs.loc[ok, q] - exact[q])
        rel = q not in ("psi1_deg", "psi2_deg", "psi3_deg")
        scale = abs(exact[q]) if rel else 1.0
        row[f"{q} bias"] = err.mean() / scale if len(err) else np.nan
        row[f"{q} rms"] = np.sqrt((err**2).mean()) / scale if len(err) else np.nan
        if not rel and len(err):
            row[f"{q} cover"] = ((obs.loc[ok, q + "_lo"] <= exact[q]) & (obs.loc[ok, q + "_hi"] >= exact[q])).mean()
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", type=int, default=100, help="noise realisations per cell")
    ap.add_argument("--out", default="accuracy_observables.csv")
    args = ap.parse_args()
    t0 = time.time()
    rows, per_track = [], []
    for beat, B in BEATS.items():
        s = sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=B, alpha=0.2))
        _, meta = s.track_table(fps=50, duration_s=1.0, length_um=LENGTH_UM, beat_hz=BEAT_HZ)
        exact = meta["simulation"]["exact_track_units"]
        cells = [dict(REFERENCE)]
        for factor, values in GRID.items():
            cells += [{**REFERENCE, factor: v} for v in values if v != REFERENCE[factor]]
        for k, cell in enumerate(cells):
            obs = run_cell(s, exact, cell, args.tracks, seed0=1000 * k)
            per_track.append(obs.assign(beat=beat, **cell))
            rows.append({"beat": beat, **cell, **summarize(obs, exact)})
    table = pd.DataFrame(rows)
    pd.concat(per_track, ignore_index=True).to_csv(args.out, index=False)
    cols = ["beat", "noise_orient_deg", "noise_pos", "fps", "rotations", "ok", "psi1_deg bias", "psi1_deg rms",
            "psi1_deg cover", "psi3_deg rms", "psi3_deg cover", "helix_radius rms", "pitch rms", "dT_rot_s rms"]
    fmt = table[cols].copy()
    for c in cols[5:]:
        fmt[c] = fmt[c].map(lambda v: "–" if not np.isfinite(v) else (f"{100 * v:.1f} %" if ("radius" in c or "pitch" in c or "dT_rot" in c) else f"{v:.3g}"))
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in fmt.itertuples(index=False):
        print("| " + " | ".join(str(v) for v in r) + " |")
    print(f"\n{len(per_track) * args.tracks} tracks in {time.time() - t0:.0f} s; per-track results in {args.out}")


if __name__ == "__main__":
    main()
