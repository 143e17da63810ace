"""Synthetic inputs in the exact layouts of the supported formats (for tests/test_io_*.py)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from spermtrack import Tracks
from spermtrack.orientation import QUAT_COLUMNS, continuous_quaternions


def helix_frame(n: int = 120, fps: float = 50.0, track_id: str = "a", radius: float = 5.0,
                pitch_speed: float = 20.0, omega: float = 6.0, offset=(0.0, 0.0, 0.0)) -> pd.DataFrame:
    """Canonical rows of a helical track with a spinning head (positions um, t s)."""
    t = np.arange(n) / fps
    rot = Rotation.from_rotvec(np.outer(t, [0, 0, omega])) * Rotation.from_rotvec([0.3, 0.2, 0.0])
    return pd.DataFrame({"track_id": track_id, "t": t, "x": offset[0] + radius * np.cos(omega * t),
                         "y": offset[1] + radius * np.sin(omega * t), "z": offset[2] + pitch_speed * t,
                         **dict(zip(QUAT_COLUMNS, continuous_quaternions(rot).T))})


def helix_tracks(n_tracks: int = 2, n: int = 120, fps: float = 50.0) -> Tracks:
    df = pd.concat([helix_frame(n, fps, f"cell{i}", offset=(10.0 * i, 0, 0)) for i in range(n_tracks)])
    return Tracks(df, {"fps": fps, "species": "synthetic"})


# ---------------------------------------------------------------- TrackMate
TM_KEYS = ["LABEL", "ID", "TRACK_ID", "QUALITY", "POSITION_X", "POSITION_Y", "POSITION_Z", "POSITION_T", "FRAME"]
TM_NAMES = ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "Z", "T", "Frame"]
TM_SHORT = ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "Z", "T", "Frame"]


def trackmate_csv(path: Path, spots: pd.DataFrame, header_rows: int = 4, length_unit: str = "micron",
                  time_unit: str = "sec") -> Path:
    """Write a TrackMate spots CSV; ``spots`` has TRACK_ID, POSITION_X/Y/Z/T, FRAME (TRACK_ID may be '')."""
    units = ["", "", "", "quality", length_unit, length_unit, length_unit, time_unit, ""]
    rows = [TM_KEYS, TM_NAMES, TM_SHORT, units][:header_rows]
    lines = [",".join(r) for r in rows]
    for i, s in enumerate(spots.itertuples(index=False)):
        lines.append(",".join([f"ID{i}", str(i), str(s.TRACK_ID), "1.0", repr(s.POSITION_X), repr(s.POSITION_Y),
                               repr(s.POSITION_Z), repr(s.POSITION_T), str(s.FRAME)]))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def trackmate_spots(df: pd.DataFrame, fps: float) -> pd.DataFrame:
    """Canonical rows -> TrackMate spot columns (track ids as integers)."""
    ids = {t: i for i, t in enumerate(pd.unique(df["track_id"]))}
    return pd.DataFrame({"TRACK_ID": df["track_id"].map(ids).astype(str), "POSITION_X": df["x"], "POSITION_Y": df["y"],
                         "POSITION_Z": df["z"], "POSITION_T": df["t"], "FRAME": np.rint(df["t"] * fps).astype(int)})


def trackmate_xml(path: Path, df: pd.DataFrame, fps: float, spatial="micron", timeunits="sec",
                  reverse_every: int = 2, extra_lonely: int = 1, filtered_out: list[str] | None = None) -> Path:
    """Write a TrackMate XML for canonical rows; every ``reverse_every``-th edge is stored target->source."""
    frames = np.rint(df["t"].to_numpy() * fps).astype(int)
    tval = df["t"].to_numpy() if timeunits == "sec" else frames.astype(float)
    spots, tracks = [], []
    sid = 1000
    ids = []
    for i, r in enumerate(df.itertuples(index=False)):
        ids.append(sid + i)
        spots.append((frames[i], f'<Spot ID="{sid + i}" name="ID{sid + i}" QUALITY="1.0" POSITION_X="{r.x!r}" '
                      f'POSITION_Y="{r.y!r}" POSITION_Z="{r.z!r}" POSITION_T="{float(tval[i])!r}" FRAME="{frames[i]}" />'))
    for j in range(extra_lonely):
        spots.append((0, f'<Spot ID="{9000 + j}" name="lonely" QUALITY="1.0" POSITION_X="1.0" POSITION_Y="1.0" '
                      f'POSITION_Z="0.0" POSITION_T="0.0" FRAME="0" />'))
    ids = np.array(ids)
    tids = df["track_id"].to_numpy()
    k = 0
    keep = []
    for n, tid in enumerate(pd.unique(tids)):
        idx = ids[tids == tid]
        edges = []
        for a, b in zip(idx[:-1], idx[1:]):
            src, tgt = (b, a) if k % reverse_every == 1 else (a, b)
            edges.append(f'<Edge SPOT_SOURCE_ID="{src}" SPOT_TARGET_ID="{tgt}" LINK_COST="0.0" />')
            k += 1
        tracks.append(f'<Track name="Track_{n}" TRACK_ID="{n}">' + "".join(edges[::-1]) + "</Track>")
        if str(tid) not in (filtered_out or []):
            keep.append(f'<TrackID TRACK_ID="{n}" />')
    by_frame = {}
    for f, s in spots:
        by_frame.setdefault(f, []).append(s)
    allspots = "".join(f'<SpotsInFrame frame="{f}">' + "".join(v) + "</SpotsInFrame>" for f, v in sorted(by_frame.items()))
    xml = (f'<?xml version="1.0" encoding="UTF-8"?>\n<TrackMate version="7.11.1"><Model spatialunits="{spatial}" '
           f'timeunits="{timeunits}"><AllSpots nspots="{len(spots)}">{allspots}</AllSpots><AllTracks>'
           f'{"".join(tracks)}</AllTracks><FilteredTracks>{"".join(keep)}</FilteredTracks></Model>'
           f'<Settings><ImageData filename="cells.tif" folder="/data" width="512" height="512" nslices="1" '
           f'nframes="{frames.max() + 1}" pixelwidth="0.5" pixelheight="0.5" voxeldepth="1.0" '
           f'timeinterval="{1.0 / fps!r}" /></Settings></TrackMate>\n')
    path.write_text(xml, encoding="utf-8")
    return path


# ---------------------------------------------------------------- SpermQ-MF
def spermq_truth(n_frames: int = 200, fps: float = 500.0, beat_hz: float = 25.0, arc_step: float = 0.5,
                 length: float = 40.0, amp: float = 0.006, roll_hz: float = 2.0, speed: float = 60.0,
                 shift: float = 0.0):
    """A planar beat in the body xi1-xi3 plane; the cell rolls slowly about its (tilted) head axis.

    Body-frame centreline: xi(s) = (amp * s^2 * (cos(k s - w t) + shift), 0, s) (um; s from the head end),
    tangent at s = 0 is exactly xi3 so the derived head axis is checkable. Returns
    ``(frames, arc, centreline (F, P, 3), head (F, 3), R (Rotation, F))``.
    """
    frames = np.arange(n_frames)
    t = frames / fps
    arc = np.arange(0.0, length + 1e-9, arc_step)
    k = 2 * np.pi / 30.0
    body = np.zeros((n_frames, len(arc), 3))
    body[:, :, 0] = amp * arc[None, :] ** 2 * (np.cos(k * arc[None, :] - 2 * np.pi * beat_hz * t[:, None]) + shift)
    body[:, :, 2] = arc[None, :]
    # fixed head axis, the cell rolling about xi3 (right-multiplied: a body-frame rotation)
    R = Rotation.from_euler("zxy", [0.5, 0.4, -0.7]) * Rotation.from_rotvec(np.outer(2 * np.pi * roll_hz * t, [0, 0, 1]))
    xi3 = R.apply([0, 0, 1])
    head = np.array([3.0, -2.0, 1.0]) - speed * np.cumsum(np.vstack([[0, 0, 0], xi3[:-1]]), axis=0) / fps
    lab = np.einsum("fij,fpj->fpi", R.as_matrix(), body) + head[:, None, :]
    return frames, arc, lab, head, R


def write_spermq(folder: Path, name: str, frames, arc, lab, decimal: str = ",", empty=None, footer: bool = True,
                 encoding: str = "latin-1") -> Path:
    """Write ``<name>_coordX/Y/Z.txt`` in SpermQ-MF's layout; ``empty`` = list of (frame_idx, arc_idx) cells left blank."""
    empty = set(empty or [])

    def num(v):
        return f"{v:.6f}".replace(".", decimal)

    for a, axis in enumerate("XYZ"):
        lines = ["time\tarc length (micron)", "\t" + "\t".join(f"{s:.3f}".replace(".", decimal) for s in arc)]
        for i, f in enumerate(frames):
            cells = ["" if (i, j) in empty else num(lab[i, j, a]) for j in range(len(arc))]
            lines.append(f"{f}\t" + "\t".join(cells) + "\t\t\t")
        if footer:
            lines += ["", "Datafile was generated by 'SpermQ-MF', (\u00a9 2013-2020: test)", "Plug-in version:\tv0.3.0"]
        (folder / f"{name}_coord{axis}.txt").write_bytes(("\n".join(lines) + "\n").encode(encoding))
    return folder / f"{name}_coordX.txt"
