"""Write examples/helix_tracks.csv: two analytic helical tracks with orientation (canonical format).

A placeholder example for `spermtrack validate` until the simulator makes realistic ones.
Run: python examples/make_helix_example.py
"""
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.io import write_tracks
from spermtrack.orientation import rotation_columns

fps, duration = 100.0, 4.0
t = np.arange(int(fps * duration)) / fps
frames = []
for i, (radius, pitch, rate) in enumerate([(5.0, 20.0, 2.0), (3.0, 10.0, 3.0)]):
    phase = 2 * np.pi * rate * t
    rot = Rotation.from_rotvec(np.outer(phase, [0, 0, 1]))
    frames.append(pd.concat([pd.DataFrame({"track_id": f"cell{i + 1}", "t": t, "x": radius * np.cos(phase),
                                           "y": radius * np.sin(phase), "z": pitch * rate * t}),
                             rotation_columns(rot)], axis=1))
out = Path(__file__).with_name("helix_tracks.csv")
write_tracks(Tracks(pd.concat(frames), {"fps": fps, "species": "synthetic",
                                         "provenance": {"command": "python examples/make_helix_example.py"}}), out)
print(out)
