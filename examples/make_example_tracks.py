"""Write examples/example_tracks.csv (+ .meta.json): synthetic cells with known beats, for infer-asymmetry.

Seven cells simulated by the package's own regularized-Stokeslet simulator (``sim``) from known
waveform parameters (a mix of symmetric and asymmetric beats, none on the LUT grid), made
dimensional (45 um flagellum, 10 Hz beat), sampled at 50 fps for 10 s, with realistic measurement
noise (0.3 um per coordinate, 3 deg orientation noise), and a random orientation and position per
cell. The true parameters and exact observables are in the sidecar (simulation.cells).

Run from the repository root:  python examples/make_example_tracks.py
Then:                           spermtrack infer-asymmetry examples/example_tracks.csv
"""
from pathlib import Path

import numpy as np

from spermtrack.io import write_tracks
from spermtrack.lut.synthetic import simulate_cells

CELLS = [
    dict(track_id="cell01", model="xyz", k=2 * np.pi, asymmetry=0.0, out_of_plane=0.3),     # symmetric
    dict(track_id="cell02", model="xyz", k=2 * np.pi, asymmetry=0.12, out_of_plane=0.2),
    dict(track_id="cell03", model="xyz", k=2 * np.pi, asymmetry=0.27, out_of_plane=0.55),
    dict(track_id="cell04", model="xyz", k=2 * np.pi, asymmetry=0.38, out_of_plane=0.08),
    dict(track_id="cell05", model="xyz", k=2 * np.pi, asymmetry=0.0, out_of_plane=0.7),     # symmetric
    dict(track_id="cell06", model="kappa", asymmetry=0.33, out_of_plane=3.3),
    dict(track_id="cell07", model="kappa", asymmetry=0.0, out_of_plane=6.5),               # symmetric
]
#: decimals written: positions to 0.1 nm and orientation to 1e-6 (far below the simulated noise)
DECIMALS = {"x": 4, "y": 4, "z": 4, "qw": 6, "qx": 6, "qy": 6, "qz": 6}
SETTINGS = dict(fps=50.0, duration_s=10.0, length_um=45.0, beat_hz=10.0, noise_pos_um=0.3, noise_orient_deg=3.0,
                seed=2026)


def main() -> Path:
    tracks = simulate_cells(CELLS, **SETTINGS)
    tracks.data = tracks.data.round({c: d for c, d in DECIMALS.items() if c in tracks.data})
    tracks.meta["provenance"] = {"command": "python examples/make_example_tracks.py",
                                 "generator": "spermtrack.lut.synthetic.simulate_cells", "settings": SETTINGS}
    out = Path(__file__).with_name("example_tracks.csv")
    write_tracks(tracks, out)
    return out


if __name__ == "__main__":
    print(main())
