"""Simulated training library for the path-mode classifier.

Each parameter point (xyz-model with k = pi, 2 pi, 3 pi over B in [0, 0.5] and alpha in
{0} + [1e-3, 1] log; kappa-model over kappa0 in [0, 0.6] and tau in {0} + [1e-3, 20] log; the
grid plus random points in the same ranges) is simulated **once** (``sim.simulate`` through
:func:`spermtrack.lut.synthetic.simulate`, ~0.25 s); the trajectory is then sampled many times:

* the **label** comes from the rules (:func:`spermtrack.classify.rule_mode`) applied to the
  features of one clean, long, finely sampled track of the point (``label_beats`` beats:
  three orientation periods, clipped to [60, 400] beats, 24 samples per beat);
* the **training rows** are the features of augmented copies: random viewing rotation and
  position, time shift, flagellum length 40-60 um, beat frequency 4-12 Hz, frame rate
  50-500 fps (log-uniform, at least 4 samples per beat), duration 6 beats to four orientation
  periods (log-uniform, at most 1600 beats) and position noise 0-0.4 um (a quarter clean).

Units of the rows: features are dimensionless (see :mod:`.features`).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Callable, Iterable

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from ..tracks import Tracks
from .features import FEATURE_COLUMNS, MODEL_FEATURES, path_features
from .rules import rule_mode

EXACT_KEYS = ["roll_per_beat_deg", "dT_rot_beats", "helix_radius", "average_path_radius",
              "wiggle_amplitude", "pitch", "progressive_speed"]


@dataclass(frozen=True)
class Point:
    """One waveform parameter point. ``model`` is ``"xyz"`` (k, B, alpha) or ``"kappa"`` (kappa0, tau)."""

    model: str
    asymmetry: float  # B or kappa0
    out_of_plane: float  # alpha or tau
    k: float = 2 * np.pi

    def cell(self) -> dict:
        """The point as a :mod:`spermtrack.lut` cell (the one place that builds ``sim`` waveforms)."""
        if self.model not in ("xyz", "kappa"):
            raise ValueError(f"unknown waveform model {self.model!r} (xyz or kappa)")
        return {"model": self.model, "k": self.k, "asymmetry": self.asymmetry, "out_of_plane": self.out_of_plane}

    @property
    def name(self) -> str:
        if self.model == "xyz":
            return f"xyz_k{self.k / np.pi:.0f}pi_B{self.asymmetry:.4g}_a{self.out_of_plane:.4g}"
        return f"kappa_k0{self.asymmetry:.4g}_tau{self.out_of_plane:.4g}"


def grid_points(n_asymmetry: int = 6, n_out_of_plane: int = 12, ks=(np.pi, 2 * np.pi, 3 * np.pi),
                kappa: bool = True, offset: bool = False) -> list[Point]:
    """The library grid (ranges of the default LUT, plus the planar beats alpha = 0, tau = 0).

    ``offset=True`` gives the staggered grid (mid-points in B/kappa0 and in log alpha/tau) used
    as a held-out test set.
    """
    def axis(lo, hi, n, log):
        if log:
            e = np.linspace(np.log10(lo), np.log10(hi), n)
            return 10 ** (e[:-1] + np.diff(e) / 2) if offset else 10 ** e
        v = np.linspace(lo, hi, n)
        return v[:-1] + np.diff(v) / 2 if offset else v

    pts = []
    alphas = ([] if offset else [0.0]) + list(axis(1e-3, 1.0, n_out_of_plane, True))
    for k in ks:
        pts += [Point("xyz", float(b), float(a), float(k)) for b in axis(0.0, 0.5, n_asymmetry, False) for a in alphas]
    if kappa:
        taus = ([] if offset else [0.0]) + list(axis(1e-3, 20.0, n_out_of_plane, True))
        pts += [Point("kappa", float(k0), float(t)) for k0 in axis(0.0, 0.6, n_asymmetry, False) for t in taus]
    return pts


@dataclass(frozen=True)
class AnalyticPoint:
    """An analytic screw-periodic swimmer (:class:`~spermtrack.classify.synthetic.AnalyticSwimmer`)."""

    roll_deg_per_beat: float
    advance: float
    radius: float
    wiggle: tuple
    model: str = "analytic"
    k: float = np.nan
    asymmetry: float = np.nan
    out_of_plane: float = np.nan

    @property
    def name(self) -> str:
        a = ",".join(f"{w:.3g}" for w in self.wiggle)
        return f"analytic_roll{self.roll_deg_per_beat:.3g}_h{self.advance:.3g}_r{self.radius:.3g}_w{a}"


def analytic_points(n: int, seed: int = 0) -> list[AnalyticPoint]:
    """``n`` analytic swimmers spread over the feature space (every rule branch, wide ranges).

    Roll 0 (15 %) or 10^U(log10 0.3, 2.2) deg/beat (slower turning is left to the simulated
    swimmers, whose noisy tracks show when it can be resolved), advance 0 (10 %) or 10^U(-3, -0.5) L/beat,
    average-path radius 0 (30 %) or 10^U(-2.5, 0.3) L, wiggle amplitude 10^U(-2, -1) L with
    random tangential (50 %) and axial (40 %) components. They teach the classifier the rules'
    geometry beyond the paths the two waveform models happen to make.
    """
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(n):
        roll = 0.0 if rng.random() < 0.15 else float(10 ** rng.uniform(np.log10(0.3), 2.2))
        advance = 0.0 if (roll > 0 and rng.random() < 0.1) else float(10 ** rng.uniform(-3, -0.5))
        radius = 0.0 if rng.random() < 0.3 else float(10 ** rng.uniform(-2.5, 0.3))
        a = float(10 ** rng.uniform(-2, -1))
        wig = (a, a * rng.uniform(0, 1) if rng.random() < 0.5 else 0.0, a * rng.uniform(0, 0.5) if rng.random() < 0.4 else 0.0)
        pts.append(AnalyticPoint(roll, advance, radius, wig))
    return pts


def random_points(n: int, seed: int = 0, kappa_fraction: float = 0.3) -> list[Point]:
    """``n`` points drawn uniformly in B / kappa0 and log-uniformly in alpha / tau over the LUT ranges.

    They fill the gaps of the grid where the mode changes quickly with alpha (e.g. HL), so the
    classifier sees every boundary; ``kappa_fraction`` of them are kappa-model points, the rest
    xyz with k drawn from pi, 2 pi, 3 pi.
    """
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(n):
        if rng.random() < kappa_fraction:
            pts.append(Point("kappa", float(rng.uniform(0, 0.6)), float(10 ** rng.uniform(-3, np.log10(20)))))
        else:
            pts.append(Point("xyz", float(rng.uniform(0, 0.5)), float(10 ** rng.uniform(-3, 0)),
                             float(np.pi * rng.integers(1, 4))))
    return pts


def label_beats(exact: dict) -> float:
    """Duration of the labelling track: three orientation periods, clipped to [60, 400] beats."""
    rot = exact.get("dT_rot_beats", math.inf)
    rot = math.inf if rot is None or not np.isfinite(rot) else float(rot)
    return float(np.clip(3 * rot, 60, 400))


def _tracks(df: pd.DataFrame, meta: dict) -> Tracks:
    meta = {k: v for k, v in meta.items() if k != "simulation"}
    return Tracks(df, meta)


def label_point(simulation) -> tuple[str, pd.DataFrame]:
    """Rule label of a simulated swimmer from one clean long track, and that track's features."""
    df, meta = simulation.track_table(beats=label_beats(simulation.exact), samples_per_beat=24, track_id="label")
    feats = path_features(_tracks(df, meta))
    return str(rule_mode(feats).iloc[0]), feats


@dataclass(frozen=True)
class Augmentation:
    """Ranges of the augmented copies (see the module docstring)."""

    n: int = 10
    planar_factor: int = 3  # planar beats (alpha = 0, tau = 0: SR, CR) get this many times n
    length_um: tuple = (40.0, 60.0)
    beat_hz: tuple = (4.0, 12.0)
    fps: tuple = (50.0, 500.0)
    min_samples_per_beat: float = 4.0
    min_beats: float = 6.0
    max_beats: float = 1600.0
    noise_um: tuple = (0.0, 0.4)
    clean_fraction: float = 0.25


def augmented_tracks(simulation, aug: Augmentation, rng: np.random.Generator, prefix: str = "aug",
                     n: int | None = None):
    """Yield ``(Tracks, description dict)`` for ``n`` (default ``aug.n``) augmented copies of one simulation."""
    rot = simulation.exact.get("dT_rot_beats", math.inf)
    rot = math.inf if rot is None or not np.isfinite(rot) else float(rot)
    hi = float(np.clip(4 * rot, 60, aug.max_beats))
    for i in range(aug.n if n is None else n):
        length = rng.uniform(*aug.length_um)
        fps = float(np.exp(rng.uniform(*np.log(aug.fps))))
        beat = rng.uniform(aug.beat_hz[0], min(aug.beat_hz[1], fps / aug.min_samples_per_beat))
        beats = float(np.exp(rng.uniform(np.log(aug.min_beats), np.log(hi))))
        noise = 0.0 if rng.random() < aug.clean_fraction else rng.uniform(*aug.noise_um)
        df, meta = simulation.track_table(fps=fps, duration_s=beats / beat, length_um=length, beat_hz=beat,
                                          track_id=f"{prefix}{i}", R0=Rotation.random(rng=rng),
                                          x0=rng.uniform(-200, 200, 3), noise_pos=noise,
                                          seed=int(rng.integers(2**31)))
        df["t"] = df["t"] + rng.uniform(0, 100)  # time shift
        yield _tracks(df, meta), dict(length_um=length, fps=fps, beat_hz=beat, beats=beats, noise_um=noise)


def simulate_point(point: Point):
    """``sim.simulate`` of one point via :mod:`spermtrack.lut`, one BLAS thread (small systems are fastest so) (or the analytic swimmer)."""
    if isinstance(point, AnalyticPoint):
        from .synthetic import AnalyticSwimmer

        return AnalyticSwimmer(point.roll_deg_per_beat, point.advance, point.radius, point.wiggle)
    from threadpoolctl import threadpool_limits

    from ..lut.synthetic import simulate  # only spermtrack.lut calls the simulator

    with threadpool_limits(1):
        return simulate([point.cell()])[0]


def point_rows(point: Point, aug: Augmentation, seed: int) -> list[dict]:
    """Simulate one point once; return its label row (``augmented=False``) and augmented rows."""
    res = simulate_point(point)
    exact = {k: res.exact.get(k, np.nan) for k in EXACT_KEYS}
    label, feats = label_point(res)
    base = {"point": point.name, **{k: v for k, v in asdict(point).items() if k != "wiggle"}, "label": label,
            **{f"exact_{k}": (float(v) if v is not None else np.nan) for k, v in exact.items()}}
    rows: list[dict[Any, Any]] = [{**base, "augmented": False, "length_um": np.nan, "fps": np.nan, "beat_hz": np.nan,
             "beats": float(feats["n_beats"].iloc[0]), "noise_um": 0.0, **feats.iloc[0].to_dict()}]
    rng = np.random.default_rng(seed)
    n = aug.n * (aug.planar_factor if point.out_of_plane == 0 else 1)
    if isinstance(point, AnalyticPoint):
        n = max(1, aug.n // 2)
    for tr, desc in augmented_tracks(res, aug, rng, n=n):
        f = path_features(tr)
        rows.append({**base, "augmented": True, **desc, **f.iloc[0].to_dict()})
    return rows


def _point_rows_star(args):
    return point_rows(*args)


def build_library(points: Iterable[Point | AnalyticPoint], aug: Augmentation = Augmentation(), workers: int = 1, seed: int = 0,
                  progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """Training table over ``points`` (one row per labelling track and per augmented copy).

    Parameters
    ----------
    points : iterable of Point
    aug : Augmentation
    workers : int
        Processes (each simulates whole points with one BLAS thread).
    seed : int
        Seed of the augmentations (point ``i`` uses ``seed + i``): the table is reproducible.
    progress : callable(done, total), optional

    Returns
    -------
    DataFrame: point description, ``label``, ``exact_*`` observables, augmentation
    parameters, ``augmented`` and the feature columns.
    """
    points = list(points)
    jobs = [(p, aug, seed + i) for i, p in enumerate(points)]
    from ..parallel import map_tasks

    rows = [r for rs in map_tasks(_point_rows_star, jobs, n_jobs=workers, progress=progress) for r in rs]
    table = pd.DataFrame(rows)
    first = ["point", "model", "k", "asymmetry", "out_of_plane", "label", "augmented", "length_um", "fps",
             "beat_hz", "beats", "noise_um"]
    exact = [c for c in table.columns if c.startswith("exact_")]
    rest = [c for c in FEATURE_COLUMNS if c in table.columns and c not in first]
    return table[first + exact + rest]


def compact(table: pd.DataFrame, digits: int = 4) -> pd.DataFrame:
    """The columns the classifier and the atlas need, floats rounded to ``digits`` significant
    digits (a small bundled file)."""
    from .model import CLASSIFIER_FEATURES

    keep = ["model", "k", "asymmetry", "out_of_plane", "label", "augmented", "length_um", "fps", "beat_hz",
            "beats", "noise_um", "exact_roll_per_beat_deg", "exact_dT_rot_beats", "feature_status",
            *CLASSIFIER_FEATURES]
    out = table[[c for c in dict.fromkeys(keep) if c in table.columns]].copy()
    for c in out.columns:
        if pd.api.types.is_float_dtype(out[c]):
            v = out[c].to_numpy(float)
            with np.errstate(divide="ignore", invalid="ignore"):
                mag = np.where(np.isfinite(v) & (v != 0), np.floor(np.log10(np.abs(v))), 0)
            out[c] = np.where(np.isfinite(v), np.round(v / 10 ** mag, digits - 1) * 10 ** mag, v)
    return out


__all__ = ["Point", "AnalyticPoint", "grid_points", "random_points", "analytic_points", "label_point", "label_beats", "Augmentation", "augmented_tracks",
           "point_rows", "simulate_point", "build_library", "compact", "MODEL_FEATURES"]
