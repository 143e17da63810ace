"""Benchmark: `spermtrack validate` on a 1,000,000-row canonical CSV (time and peak memory).

    python examples/benchmark_validate.py [--rows 1000000] [--tracks 1000] [--keep DIR]

Writes a synthetic canonical table (helical tracks with quaternions, 9 columns) to a temporary
folder, then runs the CLI in a subprocess and reports wall time and peak resident memory
(``ru_maxrss`` of the child). Validation streams the file in chunks, so memory stays bounded
by the chunk size, not the file size.
"""
from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation


def make_table(rows: int, tracks: int, fps: float = 100.0) -> pd.DataFrame:
    per = rows // tracks
    t = np.tile(np.arange(per) / fps, tracks)
    tid = np.repeat([f"cell{i:05d}" for i in range(tracks)], per)
    rot = Rotation.from_rotvec(np.outer(t, [0.0, 0.0, 5.0]))
    q = rot.as_quat(scalar_first=True)
    return pd.DataFrame({"track_id": tid, "t": t, "x": 5 * np.cos(5 * t), "y": 5 * np.sin(5 * t), "z": 20 * t,
                         "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--tracks", type=int, default=1000)
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the CSV in")
    args = ap.parse_args()
    folder = args.keep or Path(tempfile.mkdtemp())
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "big.csv"
    if not path.exists():
        from spermtrack import Tracks
        from spermtrack.io import write_tracks

        write_tracks(Tracks(make_table(args.rows, args.tracks), {"fps": 100.0}), path)
    size_mb = path.stat().st_size / 1e6
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "spermtrack", "validate", str(path), "--format", "csv"],
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"rows={args.rows} tracks={args.tracks} file={size_mb:.0f} MB exit={proc.returncode} "
          f"wall={wall:.2f} s peak_rss={peak_mb:.0f} MB")
    if proc.returncode != 0:
        print(proc.stdout[-2000:], proc.stderr[-2000:])


if __name__ == "__main__":
    main()
