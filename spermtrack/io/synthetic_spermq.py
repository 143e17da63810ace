"""Realistic synthetic SpermQ-MF exports with known faults (for tests, examples and benchmarks).

:func:`write_synthetic_spermq` takes a flagellum centreline (long table ``track_id, t, s, x, y,
z``: time in s, arclength ``s`` from the head end and positions in um -- e.g. a simulated
swimmer's centreline made dimensional, or any ``Tracks.centreline``) and writes the three files
``<stem>_coordX.txt``, ``_coordY.txt``, ``_coordZ.txt`` in SpermQ-MF's layout (tab separated;
line 1 ``time<TAB>arc length (micron)``; line 2 the arc positions; one line per frame with the
frame index and one cell per arc position, empty = missing; a free-text footer), with seeded
faults of the kinds found in real multifocal recordings:

* **NaN frames** -- every cell of the frame empty (``"nan"``); optionally one long run of them
  (``long_gap_frames``, ``"long_gap"``);
* **partial frames** -- the proximal cells after the head point (arc 0.5-5.5 um) empty in the X
  file only: the importer treats those points as missing, so the head point survives but the
  head axis cannot be fitted (``"partial"``);
* **jump frames** -- the whole trace displaced by 15-22 um in a random direction (a
  mis-localised head, ``"jump"``);
* **late trace starts** -- the trace begins 15-35 um down the flagellum: the cell at arc 0
  holds the point at arclength ``s0``, the proximal part is missing and the last ``s0`` um of
  cells are empty, so arc 0 is not the head (``"late_start"``);
* **localisation noise** -- Gaussian, z noise larger near the head (``z_noise_head_um`` at arc 0
  falling linearly to ``z_noise_far_um`` at ``z_noise_ramp_um`` and beyond), x and y noise
  ``xy_noise_um``;
* **file quirks** -- decimal commas (or points), Latin-1 encoding with a non-ASCII footer,
  trailing empty cells.

The returned :class:`SyntheticExport` holds the ground truth: which frame carries which fault,
the noise-free head positions and the noise-free centreline on the written arc grid.

This module does not import the simulator: callers simulate (``sim.simulate``) and pass the
centreline.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

FAULT_KINDS = ("nan", "long_gap", "partial", "jump", "late_start")


@dataclass(frozen=True)
class ExportFaults:
    """Which faults to write, how many and how large (lengths in um).

    Attributes
    ----------
    nan_frames, partial_frames, jump_frames, late_start_frames : int
        Number of isolated frames of each kind (module docstring). Faulty frames are at least
        ``min_spacing`` frames apart and never within ``min_spacing`` frames of either end.
    long_gap_frames : int
        Length of one run of consecutive empty frames in the middle of the recording (0: none).
    jump_um, late_start_um : (float, float)
        Uniform ranges of the jump distance and of the arclength at which a late trace starts.
    z_noise_head_um, z_noise_far_um, z_noise_ramp_um : float
        z noise standard deviation at arc 0, beyond ``z_noise_ramp_um``, linear in between.
    xy_noise_um : float
        x and y noise standard deviation (every arc position).
    decimal : {",", "."}
        Decimal separator written.
    encoding : str
        File encoding (``"latin-1"`` as SpermQ-MF; the footer has a "©").
    footer : bool
        Write SpermQ-MF's free-text footer.
    min_spacing : int
        Minimum distance in frames between two faulty frames.
    """

    nan_frames: int = 3
    partial_frames: int = 2
    jump_frames: int = 3
    late_start_frames: int = 3
    long_gap_frames: int = 0
    jump_um: tuple[float, float] = (15.0, 22.0)
    late_start_um: tuple[float, float] = (15.0, 35.0)
    z_noise_head_um: float = 0.56
    z_noise_far_um: float = 0.25
    z_noise_ramp_um: float = 2.5
    xy_noise_um: float = 0.1
    decimal: str = ","
    encoding: str = "latin-1"
    footer: bool = True
    min_spacing: int = 6

    @classmethod
    def none(cls, **kw) -> "ExportFaults":
        """No faults and no noise (a clean export); keyword arguments override."""
        base: dict[str, Any] = dict(nan_frames=0, partial_frames=0, jump_frames=0, late_start_frames=0, long_gap_frames=0,
                    z_noise_head_um=0.0, z_noise_far_um=0.0, xy_noise_um=0.0)
        base.update(kw)
        return cls(**base)


@dataclass
class SyntheticExport:
    """What :func:`write_synthetic_spermq` wrote and the ground truth.

    Attributes
    ----------
    path : Path
        The ``_coordX.txt`` file (pass it to :func:`spermtrack.io.read_tracks`).
    files : list of Path
        The three files.
    frames : ndarray (F,)
        Frame indices written; ``t = frames / fps``.
    fps : float
    arc : ndarray (P,)
        Arc positions written (um).
    truth : pandas.DataFrame
        One row per frame: ``frame, t, fault`` ("" for a clean frame, else one of
        :data:`FAULT_KINDS`), ``size_um`` (jump distance or late-start arclength, else 0),
        ``x, y, z`` the noise-free head position (um).
    centreline : ndarray (F, P, 3)
        Noise-free centreline on the arc grid (um), before any fault.
    faults : ExportFaults
    seed : int or None
    """

    path: Path
    files: list[Path]
    frames: np.ndarray
    fps: float
    arc: np.ndarray
    truth: pd.DataFrame
    centreline: np.ndarray = field(repr=False)
    faults: ExportFaults = field(default_factory=ExportFaults)
    seed: int | None = None

    def fault_frames(self, *kinds: str) -> np.ndarray:
        """Row positions (0-based frame rows) of the faults of the given kinds (all kinds if none)."""
        kinds = kinds or FAULT_KINDS
        return np.flatnonzero(self.truth["fault"].isin(kinds).to_numpy())


def _centreline_array(centreline: pd.DataFrame, track_id: str | None, arc_step_um: float,
                      fps: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Long table -> (t (F,), arc (P,), c (F, P, 3)) resampled on a uniform arc grid."""
    need = {"track_id", "t", "s", "x", "y", "z"}
    missing = need - set(centreline.columns)
    if missing:
        raise ValueError(f"centreline table needs columns {sorted(need)}; missing {sorted(missing)}")
    cl = centreline
    ids = pd.unique(cl["track_id"].astype(str))
    if track_id is None:
        if len(ids) != 1:
            raise ValueError(f"centreline table holds {len(ids)} tracks ({', '.join(ids[:5])}...): choose one with track_id=")
        track_id = ids[0]
    cl = cl[cl["track_id"].astype(str) == str(track_id)]
    if cl.empty:
        raise ValueError(f"no centreline rows for track {track_id!r}")
    if not np.isfinite(cl[["t", "s", "x", "y", "z"]].to_numpy(float)).all():
        raise ValueError(f"track {track_id!r}: the centreline must be finite (it is the noise-free truth)")
    cl = cl.sort_values(["t", "s"], kind="stable")
    groups = list(cl.groupby("t", sort=True))
    t = np.array([g[0] for g in groups], float)
    if len(t) < 2:
        raise ValueError(f"track {track_id!r}: the centreline needs at least 2 frames")
    length = min(float(g["s"].max() - g["s"].min()) for _, g in groups)
    if not arc_step_um > 0 or length < 2 * arc_step_um:
        raise ValueError(f"arc_step_um={arc_step_um} must be > 0 and at most half the flagellum length ({length:g} um)")
    arc = np.arange(0.0, length + 1e-9, arc_step_um)
    c = np.empty((len(t), len(arc), 3))
    for i, (_, g) in enumerate(groups):
        s = g["s"].to_numpy(float) - float(g["s"].min())
        for k, col in enumerate("xyz"):
            c[i, :, k] = np.interp(arc, s, g[col].to_numpy(float))
    if fps is None:
        fps = 1.0 / float(np.median(np.diff(t)))
    return t, arc, c, float(fps)


def _pick_frames(rng: np.random.Generator, n_frames: int, counts: dict[str, int], spacing: int,
                 taken: np.ndarray) -> dict[str, np.ndarray]:
    """Isolated frames for each fault kind, ``spacing`` apart, away from the ends and ``taken``."""
    free = np.ones(n_frames, bool)
    free[:spacing] = free[n_frames - spacing:] = False
    for busy in np.flatnonzero(taken):
        free[max(0, busy - spacing):busy + spacing + 1] = False
    out = {}
    for kind, n in counts.items():
        chosen = []
        for _ in range(int(n)):
            cand = np.flatnonzero(free)
            if not len(cand):
                raise ValueError(f"recording too short ({n_frames} frames) for the requested faults "
                                 f"at min_spacing={spacing}")
            f = int(rng.choice(cand))
            chosen.append(f)
            free[max(0, f - spacing):f + spacing + 1] = False
        out[kind] = np.array(sorted(chosen), int)
    return out


def _random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _write_axis(path: Path, frames: np.ndarray, arc: np.ndarray, values: np.ndarray, faults: ExportFaults) -> None:
    dec = faults.decimal

    def fmt(v: float) -> str:
        return "" if not np.isfinite(v) else f"{v:.6f}".replace(".", dec)

    lines = ["time\tarc length (micron)", "\t" + "\t".join(f"{s:.3f}".replace(".", dec) for s in arc)]
    for f, row in zip(frames, values):
        lines.append(f"{int(f)}\t" + "\t".join(fmt(v) for v in row) + "\t" * 15)
    if faults.footer:
        lines += ["", "Datafile was generated by 'SpermQ-MF', (\u00a9 2013-2020: synthetic export of spermtrack)",
                  "Plug-in version:\tv0.3.0"]
    path.write_bytes(("\n".join(lines) + "\n").encode(faults.encoding))


def write_synthetic_spermq(centreline: pd.DataFrame, stem: str | Path, *, faults: ExportFaults | None = None,
                           seed: int | None = 0, fps: float | None = None, arc_step_um: float = 0.55,
                           track_id: str | None = None) -> SyntheticExport:
    """Write a SpermQ-MF three-file export of one cell's centreline with seeded faults.

    Parameters
    ----------
    centreline : pandas.DataFrame
        Long table ``track_id, t, s, x, y, z`` (t in s, s and positions in um; ``s`` from the
        head end, ``s = 0`` the head point). One track, or choose one with ``track_id``. It is
        the noise-free truth: it must be finite.
    stem : str or Path
        Output prefix: writes ``<stem>_coordX.txt``, ``_coordY.txt``, ``_coordZ.txt`` (the
        folder must exist).
    faults : ExportFaults, optional
        Faults and noise (default :class:`ExportFaults()`; :meth:`ExportFaults.none` for a clean
        export).
    seed : int, optional
        Seed of ``numpy.random.default_rng``: the same seed writes the same files.
    fps : float, optional
        Frame rate (frames per s); default ``1 / median(diff(t))``. Frame index = ``round(t fps)``.
    arc_step_um : float
        Spacing of the written arc positions (um; SpermQ-MF's default export uses 0.55 um).
    track_id : str, optional
        Which track of ``centreline`` to write.

    Returns
    -------
    SyntheticExport
        Paths, frames, arc grid and the per-frame ground truth.
    """
    faults = faults or ExportFaults()
    if faults.decimal not in (",", "."):
        raise ValueError(f"decimal must be ',' or '.', got {faults.decimal!r}")
    t, arc, clean, fps = _centreline_array(centreline, track_id, arc_step_um, fps)
    rng = np.random.default_rng(seed)
    F, P = clean.shape[:2]
    frames = np.rint(t * fps).astype(int)
    if len(np.unique(frames)) != F:
        raise ValueError(f"fps={fps:g} maps two centreline times to the same frame index")
    fault = np.array([""] * F, dtype=object)
    size = np.zeros(F)
    taken = np.zeros(F, bool)
    if faults.long_gap_frames:
        n = int(faults.long_gap_frames)
        if n > F - 4 * faults.min_spacing:
            raise ValueError(f"long_gap_frames={n} does not fit in {F} frames")
        start = F // 2 - n // 2
        fault[start:start + n] = "long_gap"
        taken[start:start + n] = True
    picked = _pick_frames(rng, F, {"nan": faults.nan_frames, "partial": faults.partial_frames,
                                   "jump": faults.jump_frames, "late_start": faults.late_start_frames},
                          faults.min_spacing, taken)
    for kind, fr in picked.items():
        fault[fr] = kind

    sigma_z = faults.z_noise_far_um + (faults.z_noise_head_um - faults.z_noise_far_um) * np.clip(
        1.0 - arc / faults.z_noise_ramp_um, 0.0, 1.0) if faults.z_noise_ramp_um > 0 else np.full(P, faults.z_noise_far_um)
    noise = np.stack([rng.normal(0.0, 1.0, (F, P)) * faults.xy_noise_um,
                      rng.normal(0.0, 1.0, (F, P)) * faults.xy_noise_um,
                      rng.normal(0.0, 1.0, (F, P)) * sigma_z[None, :]], axis=-1)
    out = clean + noise
    for f in np.flatnonzero(fault == "jump"):
        size[f] = rng.uniform(*faults.jump_um)
        out[f] += size[f] * _random_directions(rng, 1)[0]
    for f in np.flatnonzero(fault == "late_start"):
        size[f] = rng.uniform(*faults.late_start_um)
        n_skip = int(round(size[f] / arc_step_um))
        size[f] = arc[n_skip] if n_skip < P else arc[-1]
        shifted = np.full((P, 3), np.nan)
        shifted[:P - n_skip] = out[f, n_skip:]
        out[f] = shifted
    out[(fault == "nan") | (fault == "long_gap")] = np.nan
    values = [out[..., a].copy() for a in range(3)]
    proximal = (arc > 0) & (arc <= 5.5)
    for f in np.flatnonzero(fault == "partial"):
        values[0][f, proximal] = np.nan
    stem = Path(stem)
    files = [stem.with_name(f"{stem.name}_coord{a}.txt") for a in "XYZ"]
    for p, v in zip(files, values):
        _write_axis(p, frames, arc, v, faults)
    truth = pd.DataFrame({"frame": frames, "t": frames / fps, "fault": fault.astype(str), "size_um": size,
                          "x": clean[:, 0, 0], "y": clean[:, 0, 1], "z": clean[:, 0, 2]})
    return SyntheticExport(files[0], files, frames, fps, arc, truth, clean, faults, seed)


def faults_dict(faults: ExportFaults) -> dict:
    """The fault settings as a JSON-able dict (for a sidecar or a report)."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(faults).items()}
