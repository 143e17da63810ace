"""Rerun recordings (``.rrd``) of tracks and simulations.

Everything is sent with rerun's columnar API (:func:`rerun.send_columns`): one call per
entity and track, whatever the number of samples, so a 100 000-sample track logs in well
under a second; a population of many tracks goes into two entities in one call each. The recording goes to a file; no viewer or network is needed. Open it with
``rerun FILE.rrd``.

Entity layout (``TID`` is the escaped track id)
-----------------------------------------------
``/world/TID/path``            static LineStrips3D: head path, segments coloured by time
``/world/TID/head``            Points3D over time: head centre (colour = time)
``/world/TID/frame``           Arrows3D over time: xi1 (red), xi2 (green), xi3 (blue) at the head
``/world/TID/average_path``    static LineStrips3D: the CASA average path (with ``casa``)
``/world/TID/head_surface``    Ellipsoids3D over time (simulations): the head in the lab frame
``/world/TID/flagellum``       LineStrips3D over time (simulations): centreline, lab frame
``/body/TID/head``, ``/body/TID/axes``  static (simulations): head and directors, body frame
``/body/TID/flagellum``        LineStrips3D over time (simulations): centreline, body frame
``/comoving/TID/flagellum, head_surface, frame``  over time (simulations): the same seen from a
                               frame that moves with the head but keeps the lab axes
``/sphere/grid``               static wire unit sphere
``/sphere/TID/orbit_xi1..3``   static LineStrips3D: the orbits of xi1..xi3 on the unit sphere
``/sphere/TID/tips``           Points3D over time: current tips of xi1..xi3
``/sphere/TID/precession_axis`` static Arrows3D (+ ``psi_circles``): estimated axis n and the
                               circles at the mean tilt angles psi_i about it
``/plots/psi/TID/psi1..3``     Scalars over time: angle between xi_i(t) and n [deg];
                               ``psi1_mean..`` the estimate from the observables table
``/plots/speed/TID/speed``     Scalars over time: instantaneous speed [length unit / time unit];
                               ``VCL_3d, VAP_3d, VSL_3d, VCL_2d, ...`` CASA values as levels
``/plots/casa/TID/LIN_3d ..``  CASA ratios LIN, STR, WOB (3D and 2D) as levels
``/world/TID/label``           static Points3D at the path start labelled with the path mode (``modes``)
``/summary/TID``               TextDocument: the mode, observables and CASA rows of the track
``/world/population/heads``    Points3D over time (more than ``detail_tracks`` tracks): every
                               track's head, one colour per track (per path mode with ``modes``)
``/world/population/paths``    static LineStrips3D: every track's path, decimated

A recording of several inputs (:func:`log_sources`) puts each input's entities below its
name: ``/world/NAME/TID/path``, ``/plots/psi/NAME/TID/psi1``, ``/summary/NAME/TID``,
``/world/NAME/population/heads``.

With many tracks (more than ``detail_tracks``, default 100) every track goes into the two
population entities (one ``send_columns`` and one static log for all of them) and an evenly
spaced sample of ``detail_tracks`` tracks also gets the per-track entities; ``max_tracks``
leaves tracks out altogether (reported as such).

Timelines: ``time`` (seconds; for dimensionless tracks ``beats``, the time in beat cycles,
shown by the viewer as a duration) and ``sample`` (row number within the track).
"""
from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from ..orientation import E3_COLUMNS, track_rotations
from ..tracks import Tracks
from .simulation import exact_observables, simulation_centreline, simulation_head_semi_axes, simulation_scale

#: xi1, xi2, xi3 drawn red, green, blue (the usual x y z convention).
AXIS_COLOURS = np.array([[228, 26, 28], [77, 175, 74], [55, 126, 184]], dtype=np.uint8)
PRECESSION_COLOUR = np.array([255, 200, 0], dtype=np.uint8)
FLAGELLUM_COLOUR = np.array([240, 240, 240], dtype=np.uint8)
HEAD_COLOUR = np.array([200, 160, 255], dtype=np.uint8)
CASA_SPEEDS = ("VCL", "VAP", "VSL")
CASA_RATIOS = ("LIN", "STR", "WOB")

#: Tracks drawn with every per-track entity by default (:func:`log_tracks` ``detail_tracks``):
#: about 0.8 MB each for 2,000 frames with orientation; the others go into the population overview.
DETAIL_TRACKS = 100
#: Points per track in the population overview's static paths.
POPULATION_PATH_POINTS = 200

#: Report columns of :func:`log_tracks`.
REPORT_COLUMNS = ["track_id", "viz_status", "n_samples", "n_drawn", "n_oriented", "entities"]


def _rr():
    import rerun as rr

    return rr


def entity_part(track_id: str) -> str:
    """Track id as one entity-path part (spaces, slashes etc. escaped)."""
    return _rr().escape_entity_path_part(str(track_id))


def time_colours(t: np.ndarray, cmap: str = "viridis") -> np.ndarray:
    """``(n, 3)`` uint8 RGB colours for times ``t`` (earliest = dark end of ``cmap``)."""
    from matplotlib import colormaps

    t = np.asarray(t, float)
    span = np.ptp(t) if len(t) else 0.0
    u = (t - t.min()) / span if span > 0 else np.zeros_like(t)
    return (colormaps[cmap](u)[:, :3] * 255).astype(np.uint8)


def timeline_name(tracks: Tracks) -> str:
    """``"time"`` for tracks in seconds, ``"beats"`` for dimensionless tracks (time in beat cycles)."""
    return "beats" if tracks.time_unit == "beat" else "time"


def default_arrow_length(tracks: Tracks) -> float:
    """Length of the body-frame arrows: 5 um (about a head length) or 0.1 L."""
    return 0.1 if tracks.length_unit == "L" else 5.0


def default_blueprint(timeline: str = "time", body_frame: bool = False, summary: bool = True):
    """The default layout: 3D lab view (+ body view), orientation sphere and the time-series plots.

    Parameters
    ----------
    timeline : str
        Timeline the plots and views follow.
    body_frame : bool
        Add the comoving- and body-frame views (simulations).
    summary : bool
        Add a tab with the per-track text summaries.
    """
    import rerun.blueprint as rrb

    spatial: list[rrb.Spatial3DView | rrb.Horizontal] = [rrb.Spatial3DView(origin="/world", name="lab frame")]
    if body_frame:
        spatial.append(rrb.Horizontal(
            rrb.Spatial3DView(origin="/comoving", name="comoving frame (moves with the head, lab axes)"),
            rrb.Spatial3DView(origin="/body", name="body frame (xi1, xi2, xi3)")))
    right = [
        rrb.Spatial3DView(origin="/sphere", name="orientation sphere (xi1 red, xi2 green, xi3 blue, n yellow)"),
        rrb.TimeSeriesView(origin="/plots/psi", name="tilt angle to the precession axis psi (deg)"),
        rrb.TimeSeriesView(origin="/plots/speed", name="speed and CASA VCL / VAP / VSL"),
        rrb.TimeSeriesView(origin="/plots/casa", name="CASA LIN / STR / WOB"),
    ]
    main: rrb.Horizontal | rrb.Tabs = rrb.Horizontal(rrb.Vertical(*spatial), rrb.Vertical(*right, row_shares=[2, 1, 1, 1]),
                          column_shares=[3, 2], name="spermtrack")
    if summary:
        main = rrb.Tabs(main, rrb.TextDocumentView(origin="/summary", name="summary"))
    return rrb.Blueprint(main, collapse_panels=False)


class _Rows:
    """First row per track id of a result table, looked up in O(1) (one pass over the table)."""

    def __init__(self, table: pd.DataFrame | None):
        self.table = None
        self.where: dict[str, int] = {}
        if table is not None and len(table) and "track_id" in table.columns:
            self.table = table.copy(deep=False)
            self.table.attrs = {}  # rows would otherwise each deep-copy the table's attrs
            for i, tid in enumerate(table["track_id"].astype(str)):
                self.where.setdefault(tid, i)

    def get(self, track_id: str) -> pd.Series | None:
        i = self.where.get(str(track_id))
        return None if i is None or self.table is None else self.table.iloc[i]


def _finite(row: pd.Series | None, key: str) -> float | None:
    if row is None or key not in row.index:
        return None
    try:
        v = float(row[key])
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def precession_axis(obs_row: pd.Series | None) -> np.ndarray | None:
    """Unit precession axis ``(nx, ny, nz)`` from an observables row, or None when not estimated."""
    comps = [_finite(obs_row, c) for c in ("nx", "ny", "nz")]
    if any(v is None for v in comps):
        return None
    n = np.asarray(comps, dtype=float)
    norm = np.linalg.norm(n)
    return n / norm if norm > 0 else None


def instantaneous_speed(t: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """``|dx/dt|`` by central differences (second order inside, first-order one-sided at the ends).

    Units: the track's length unit per time unit. Needs at least two samples.
    """
    return np.linalg.norm(np.gradient(positions, t, axis=0, edge_order=1), axis=1)


def tilt_angles(axes: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Instantaneous angle in degrees between each row of ``axes`` ``(m, 3)`` and the unit vector ``n``.

    A display quantity: its time average over whole rotations is psi_i for noise-free data;
    the estimator in :mod:`spermtrack.observables` also corrects the bias noise adds to it.
    ``atan2(|a x n|, a . n)`` stays accurate near 0 and 180 deg, unlike ``arccos``.
    """
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(axes, n), axis=-1), axes @ n))


def _circle(n: np.ndarray, polar_deg: float, m: int = 121) -> np.ndarray:
    """Points on the unit sphere at polar angle ``polar_deg`` about the unit vector ``n``."""
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    phi = np.linspace(0, 2 * np.pi, m)
    th = np.radians(polar_deg)
    return np.cos(th) * n + np.sin(th) * (np.outer(np.cos(phi), a) + np.outer(np.sin(phi), b))


def _sphere_grid(step_deg: float = 30.0) -> list[np.ndarray]:
    phi = np.linspace(0, 2 * np.pi, 121)
    strips = []
    for lat in np.arange(-90 + step_deg, 90, step_deg):
        c, s = np.cos(np.radians(lat)), np.sin(np.radians(lat))
        strips.append(np.column_stack([c * np.cos(phi), c * np.sin(phi), np.full_like(phi, s)]))
    th = np.linspace(0, np.pi, 61)
    for lon in np.arange(0, 180, step_deg):
        ang = np.radians(lon)
        strips.append(np.column_stack([np.sin(th) * np.cos(ang), np.sin(th) * np.sin(ang), np.cos(th)]))
        strips.append(np.column_stack([-np.sin(th) * np.cos(ang), -np.sin(th) * np.sin(ang), np.cos(th)]))
    return strips


def _segments(points: np.ndarray, max_segments: int) -> list[np.ndarray]:
    """Split a polyline into at most ``max_segments`` consecutive, touching pieces."""
    n = len(points)
    k = int(max(1, min(max_segments, n - 1)))
    edges = np.linspace(0, n - 1, k + 1).round().astype(int)
    return [points[a:b + 1] for a, b in zip(edges[:-1], edges[1:])]


def _markdown(track_id: str, rows: dict[str, pd.Series | None], units: dict) -> str:
    lines = [f"# track {track_id}", "", f"units: length {units.get('length', 'um')}, "
             f"time {units.get('time', 's')}", ""]
    for title, row in rows.items():
        if row is None:
            continue
        lines += [f"## {title}", "", "| quantity | value |", "|---|---|"]
        for k, v in row.items():
            if k == "track_id":
                continue
            if isinstance(v, (float, np.floating)):
                if not np.isfinite(v):
                    continue
                v = f"{v:.5g}"
            lines.append(f"| {k} | {v} |")
        lines.append("")
    return "\n".join(lines)


class _Logger:
    """Sends one track's entities to an open recording stream (columnar)."""

    def __init__(self, rec, timeline: str, prefix: str = ""):
        self.rr = _rr()
        self.rec = rec
        self.timeline = timeline
        self.prefix = prefix  # "" or "SOURCE/": the entity-path part of an input of a batch
        self.entities: list[str] = []

    def index(self, t: np.ndarray, sample: np.ndarray):
        return [self.rr.TimeColumn(self.timeline, duration=np.asarray(t, float)),
                self.rr.TimeColumn("sample", sequence=np.asarray(sample, np.int64))]

    def columns(self, entity: str, index, columns) -> None:
        self.rec.send_columns(entity, indexes=index, columns=columns)
        self.entities.append(entity)

    def static(self, entity: str, archetype) -> None:
        self.rec.log(entity, archetype, static=True)
        self.entities.append(entity)

    def level(self, entity: str, t0: float, t1: float, value: float, name: str, colour) -> None:
        """A constant value drawn as a line over the track's time span."""
        rr = self.rr
        self.rec.log(entity, rr.SeriesLines(names=name, colors=colour, widths=1.0), static=True)
        self.columns(entity, [rr.TimeColumn(self.timeline, duration=[t0, t1])],
                     rr.Scalars.columns(scalars=[value, value]))

    def series(self, entity: str, index, values: np.ndarray, name: str, colour) -> None:
        rr = self.rr
        self.rec.log(entity, rr.SeriesLines(names=name, colors=colour, widths=1.5), static=True)
        self.columns(entity, index, rr.Scalars.columns(scalars=np.asarray(values, float)))


def _log_one(lg: _Logger, tid: str, rows: pd.DataFrame, tracks: Tracks, obs_row, casa_row, mode_row,
             arrow_length: float, max_path_segments: int, centreline: np.ndarray | None,
             head_semi_axes: Sequence[float] | None) -> dict:
    rr = lg.rr
    ep = lg.prefix + entity_part(tid)
    t_all = rows["t"].to_numpy(float)
    pos_all = np.array(Tracks.positions(rows), float)
    notes = []
    if len(pos_all) and np.isnan(pos_all[:, 2]).all():
        pos_all[:, 2] = 0.0
        notes.append("2D track: drawn in the z = 0 plane")
    good = np.isfinite(pos_all).all(axis=1) & np.isfinite(t_all)
    if not good.all():
        notes.append(f"{int((~good).sum())} rows with non-finite t or position not drawn "
                     f"(rows {_rows_text(np.flatnonzero(~good))})")
    sample = np.flatnonzero(good)
    t, pos = t_all[good], pos_all[good]
    n = len(t)
    if n == 0:
        return {"viz_status": "nothing to draw: no finite positions", "n_drawn": 0, "n_oriented": 0}
    idx = lg.index(t, sample)
    colours = time_colours(t)

    # --- head path and head ------------------------------------------------------------------
    if n >= 2:
        segs = _segments(pos, max_path_segments)
        seg_t = np.array([t[min(len(t) - 1, i)] for i in np.linspace(0, n - 1, len(segs)).round().astype(int)])
        lg.static(f"/world/{ep}/path", rr.LineStrips3D(segs, colors=time_colours(seg_t), radii=rr.Radius.ui_points(1.5)))
    lg.columns(f"/world/{ep}/head", idx, rr.Points3D.columns(positions=pos, colors=colours).partition(np.ones(n, int)))

    # --- orientation: body-frame arrows, sphere orbits, psi time series ------------------------
    axes = _orientation_axes(rows)
    n_oriented = 0
    if axes is not None:
        axes = axes[good]
        ok = np.isfinite(axes).all(axis=(1, 2))
        n_oriented = int(ok.sum())
        if n_oriented < n:
            notes.append(f"{n - n_oriented} drawn row(s) without orientation")
    if n_oriented and axes is not None:
        k = axes.shape[1]  # 3 (full orientation) or 1 (xi3 only)
        a, pa_, ta, sa = axes[ok], pos[ok], t[ok], sample[ok]
        idx_o = lg.index(ta, sa)
        cols = AXIS_COLOURS if k == 3 else AXIS_COLOURS[2:]
        lg.columns(f"/world/{ep}/frame", idx_o, rr.Arrows3D.columns(
            origins=np.repeat(pa_, k, axis=0), vectors=(a * arrow_length).reshape(-1, 3),
            colors=np.tile(cols, (len(a), 1))).partition(np.full(len(a), k)))
        names = ["xi1", "xi2", "xi3"] if k == 3 else ["xi3"]
        for j, name in enumerate(names):
            lg.static(f"/sphere/{ep}/orbit_{name}", rr.LineStrips3D([a[:, j]], colors=cols[j], radii=rr.Radius.ui_points(1.0)))
        lg.columns(f"/sphere/{ep}/tips", idx_o, rr.Points3D.columns(
            positions=a.reshape(-1, 3), colors=np.tile(cols, (len(a), 1))).partition(np.full(len(a), k)))
        nvec = precession_axis(obs_row)
        if nvec is None and obs_row is not None:
            reason = obs_row.get("status", "") if hasattr(obs_row, "get") else ""
            notes.append(f"no precession axis to draw ({reason or 'nx, ny, nz not finite'})")
        if nvec is not None:
            # n oriented so that psi3 < 90 deg (only for display; the table is not changed)
            if np.nanmean(a[:, -1] @ nvec) < 0:
                nvec = -nvec
            lg.static(f"/sphere/{ep}/precession_axis", rr.Arrows3D(origins=[-1.3 * nvec], vectors=[2.6 * nvec],
                                                                  colors=PRECESSION_COLOUR, labels="n"))
            circles, circle_cols = [], []
            for j, name in enumerate(names):
                num = name[-1]
                lg.series(f"/plots/psi/{ep}/psi{num}", idx_o, tilt_angles(a[:, j], nvec), f"{tid} psi{num}", cols[j])
                mean = _finite(obs_row, f"psi{num}_deg")
                if mean is not None:
                    lg.level(f"/plots/psi/{ep}/psi{num}_mean", ta[0], ta[-1], mean, f"{tid} psi{num} estimate", cols[j] // 2)
                    circles.append(_circle(nvec, mean))
                    circle_cols.append(cols[j] // 2)
            if circles:
                lg.static(f"/sphere/{ep}/psi_circles", rr.LineStrips3D(circles, colors=np.array(circle_cols)))

    # --- speed and CASA ----------------------------------------------------------------------
    if n >= 2:
        lg.series(f"/plots/speed/{ep}/speed", idx, instantaneous_speed(t, pos), f"{tid} speed", [200, 200, 200])
    if casa_row is not None:
        avg = _casa_average_path(pos, casa_row)
        if avg is not None:
            lg.static(f"/world/{ep}/average_path", rr.LineStrips3D([avg], colors=[255, 127, 0],
                                                                   radii=rr.Radius.ui_points(2.0)))
        palette = {"VCL": [228, 26, 28], "VAP": [255, 127, 0], "VSL": [152, 78, 163],
                   "LIN": [228, 26, 28], "STR": [255, 127, 0], "WOB": [152, 78, 163]}
        for group, params in (("speed", CASA_SPEEDS), ("casa", CASA_RATIOS)):
            for p in params:
                for dim in ("3d", "2d"):
                    v = _finite(casa_row, f"{p}_{dim}")
                    if v is not None:
                        c = np.array(palette[p]) if dim == "3d" else np.array(palette[p]) // 2
                        lg.level(f"/plots/{group}/{ep}/{p}_{dim}", t[0], t[-1], v, f"{tid} {p} {dim.upper()}", c)

    # --- simulation: flagellum and head surface in the lab and body frames --------------------
    if centreline is not None:
        notes += _log_simulation_parts(lg, ep, rows, good, t, sample, pos, centreline, head_semi_axes, arrow_length)

    if mode_row is not None and isinstance(mode_row.get("mode"), str):
        conf = _finite(mode_row, "mode_confidence")
        text = f"{tid}: {mode_row['mode']}" + (f" ({conf:.0%})" if conf is not None else "")
        lg.static(f"/world/{ep}/label", rr.Points3D([pos[0]], labels=text, colors=[255, 255, 255],
                                                   radii=rr.Radius.ui_points(3.0), show_labels=True))
    mode_cols = None if mode_row is None else mode_row[[c for c in mode_row.index if not str(c).startswith("path_")]]
    summary = _markdown(tid, {"path mode": mode_cols, "observables": obs_row, "CASA": casa_row},
                        tracks.meta.get("units", {}))
    lg.static(f"/summary/{ep}", rr.TextDocument(summary, media_type=rr.MediaType.MARKDOWN))
    return {"viz_status": "ok" + ("; " + "; ".join(notes) if notes else ""), "n_drawn": n, "n_oriented": n_oriented}


def _casa_average_path(pos: np.ndarray, casa_row: pd.Series) -> np.ndarray | None:
    """The CASA average path (VAP path) with the table's window, by :mod:`spermtrack.casa` itself."""
    fps, window_s = _finite(casa_row, "fps"), _finite(casa_row, "window_s")
    if fps is None or window_s is None:
        return None
    try:
        from ..casa.geometry import centred_average
        from ..casa.parameters import window_frames

        avg, _ = centred_average(pos, window_frames(window_s, fps))
    except (ImportError, ValueError):
        return None
    return avg if len(avg) >= 2 else None


def _rows_text(rows: np.ndarray) -> str:
    from ..problems import format_rows

    return format_rows(rows.tolist())


def _orientation_axes(rows: pd.DataFrame) -> np.ndarray | None:
    """``(n, 3, 3)`` directors ``[xi1, xi2, xi3]`` per row, ``(n, 1, 3)`` for xi3 only, or None.

    Rows without a finite orientation are NaN (so the caller can report them).
    """
    from ..orientation import QUAT_COLUMNS, orientation_kind

    kind = orientation_kind(rows)
    if kind is None:
        return None
    if kind == "e3":
        e3 = rows[E3_COLUMNS].to_numpy(float)
        e3 = e3 / np.linalg.norm(e3, axis=1, keepdims=True)
        return e3[:, None, :]
    cols = QUAT_COLUMNS if kind == "quaternion" else E3_COLUMNS + ["e1x", "e1y", "e1z"]
    ok = rows[cols].notna().all(axis=1).to_numpy()
    out = np.full((len(rows), 3, 3), np.nan)
    rot = track_rotations(rows[ok])
    if rot is None:
        return None
    out[ok] = np.swapaxes(rot.as_matrix(), 1, 2)  # rows of out[i] are the columns xi1, xi2, xi3
    return out


def _log_simulation_parts(lg: _Logger, ep: str, rows: pd.DataFrame, good: np.ndarray, t: np.ndarray,
                          sample: np.ndarray, pos: np.ndarray, centreline: np.ndarray,
                          head_semi_axes: Sequence[float] | None, arrow_length: float) -> list[str]:
    rr = lg.rr
    centreline = np.asarray(centreline, float)
    if centreline.ndim != 3 or centreline.shape[0] != len(rows) or centreline.shape[2] != 3:
        raise ValueError(f"centreline for track {ep} must have shape (n_rows={len(rows)}, P, 3), "
                         f"got {centreline.shape}")
    cl = centreline[good]
    n, p = cl.shape[:2]
    idx = lg.index(t, sample)
    lg.columns(f"/world/{ep}/flagellum", idx, rr.LineStrips3D.columns(
        strips=list(cl), colors=np.tile(FLAGELLUM_COLOUR, (n, 1))).partition(np.ones(n, int)))
    notes = []
    # body-frame parts: only the rows that have an orientation (an imported centreline can have frames without)
    sub = rows[good]
    ocols = [c for c in ("qw", "qx", "qy", "qz", *E3_COLUMNS, "e1x", "e1y", "e1z") if c in sub.columns]
    oriented = np.isfinite(sub[ocols].to_numpy(float)).all(axis=1) if ocols else np.zeros(len(sub), bool)
    if ocols and not oriented.all():
        notes.append(f"{int((~oriented).sum())} row(s) without orientation not drawn in the body frame")
        sub, cl, pos, t, sample = sub[oriented], cl[oriented], pos[oriented], t[oriented], sample[oriented]
        n = len(cl)
        idx = lg.index(t, sample)
    rot = track_rotations(sub) if len(sub) else None
    if rot is None:
        return notes + ["no orientation: body-frame view and head surface not drawn"]
    # comoving frame: translates with the head, keeps the lab axes (the paper's Figs. 1 and 6)
    rel = cl - pos[:, None, :]
    lg.columns(f"/comoving/{ep}/flagellum", idx, rr.LineStrips3D.columns(
        strips=list(rel), colors=np.tile(FLAGELLUM_COLOUR, (n, 1))).partition(np.ones(n, int)))
    m = rot.as_matrix()
    lg.columns(f"/comoving/{ep}/frame", idx, rr.Arrows3D.columns(
        origins=np.zeros((3 * n, 3)), vectors=(np.swapaxes(m, 1, 2) * arrow_length).reshape(-1, 3),
        colors=np.tile(AXIS_COLOURS, (n, 1))).partition(np.full(n, 3)))
    # body frame: xi = R^T (x - x0)
    body = np.einsum("nji,npj->npi", m, rel)
    lg.columns(f"/body/{ep}/flagellum", idx, rr.LineStrips3D.columns(
        strips=list(body), colors=np.tile(FLAGELLUM_COLOUR, (n, 1))).partition(np.ones(n, int)))
    lg.static(f"/body/{ep}/axes", rr.Arrows3D(origins=np.zeros((3, 3)), vectors=np.eye(3) * arrow_length,
                                              colors=AXIS_COLOURS, labels=["xi1", "xi2", "xi3"]))
    if head_semi_axes is not None:
        half = np.asarray(head_semi_axes, float)
        lg.static(f"/body/{ep}/head", rr.Ellipsoids3D(half_sizes=[half], colors=HEAD_COLOUR,
                                                      fill_mode=rr.components.FillMode.Solid))
        for frame, centres in (("world", pos), ("comoving", np.zeros_like(pos))):
            lg.columns(f"/{frame}/{ep}/head_surface", idx, rr.Ellipsoids3D.columns(
                centers=centres, half_sizes=np.tile(half, (n, 1)), quaternions=rot.as_quat(),  # xyzw for rerun
                colors=np.tile(HEAD_COLOUR, (n, 1))))
    else:
        notes.append("head semi-axes unknown: head surface not drawn")
    return notes


def log_tracks(tracks: Tracks, path: str | Path, observables: pd.DataFrame | None = None,
               casa: pd.DataFrame | None = None, *, modes: pd.DataFrame | None = None,
               track_ids: Sequence[str] | None = None,
               centreline: Mapping[str, np.ndarray] | None = None,
               head_semi_axes: Sequence[float] | None = None, arrow_length: float | None = None,
               max_path_segments: int = 64, blueprint: bool = True, max_tracks: int | None = None,
               detail_tracks: int | None = DETAIL_TRACKS,
               application_id: str = "spermtrack", recording_name: str | None = None) -> pd.DataFrame:
    """Write a rerun recording (``.rrd``) of tracks, with their observables and CASA values.

    Parameters
    ----------
    tracks : Tracks
        Canonical track table. Positions in ``tracks.length_unit`` (um or L), time in
        ``tracks.time_unit`` (s or beats); both are kept as they are in the recording.
    path : str or Path
        Output ``.rrd`` file (overwritten).
    observables : DataFrame, optional
        :func:`spermtrack.observables.estimate` output. Used columns: ``nx, ny, nz`` (precession
        axis, drawn on the sphere; psi(t) is the angle of each director to it) and
        ``psi1_deg..psi3_deg`` (drawn as levels and as circles on the sphere).
    casa : DataFrame, optional
        :func:`spermtrack.casa.casa` output: ``VCL/VAP/VSL_3d|2d`` go into the speed plot,
        ``LIN/STR/WOB_3d|2d`` into the CASA plot, as constant levels over the track.
    modes : DataFrame, optional
        :func:`spermtrack.classify.classify` output: ``mode`` (and ``mode_confidence``) label
        the start of each path; the mode columns go into the summary.
    track_ids : sequence of str, optional
        Only these tracks (default all). Unknown ids raise ``ValueError``.
    centreline : mapping track_id -> array (n_rows, P, 3), optional
        Lab-frame flagellum centreline per row of that track (simulations), same length unit.
        Draws the flagellum in the lab and body frames and, with ``head_semi_axes``, the head.
    head_semi_axes : (a1, a2, a3), optional
        Head ellipsoid semi-axes along xi1, xi2, xi3, in the track's length unit.
    arrow_length : float, optional
        Length of the body-frame arrows in the length unit (default 5 um or 0.1 L).
    max_path_segments : int
        The static path is drawn as this many coloured pieces (colour = time).
    blueprint : bool
        Store the default layout (:func:`default_blueprint`) in the file.
    max_tracks : int or None
        Draw at most this many tracks: an evenly spaced sample in track order (deterministic).
        The others get a report row saying they were left out. ``None`` or 0 (default): every track.
    detail_tracks : int or None
        With more tracks than this (default :data:`DETAIL_TRACKS`), every track is drawn in the
        population overview (``/world/population/heads`` over time and ``/world/population/paths``,
        two entities for all tracks, about 35 kB per 2,000-frame track) and only an evenly spaced
        sample of ``detail_tracks`` tracks gets the per-track entities above (about 0.8 MB
        each). ``None``: every track in detail.

    Returns
    -------
    DataFrame
        One row per logged track: ``track_id, viz_status`` ("ok" or the reason/notes),
        ``n_samples, n_drawn`` (rows with finite position), ``n_oriented`` (rows with an
        orientation), ``entities`` (number of entity paths written).
    """
    rr = _rr()
    path = Path(path)
    centreline = dict(centreline or {})
    _wanted_ids(tracks, track_ids)  # unknown ids: ValueError before any file is written
    rec = rr.RecordingStream(application_id, recording_id=str(uuid.uuid4()))
    bp = default_blueprint(timeline_name(tracks), body_frame=bool(centreline)) if blueprint else None
    rec.save(str(path), default_blueprint=bp)
    if recording_name:
        rec.send_recording_name(recording_name)
    try:
        lg = _Logger(rec, timeline_name(tracks))
        _log_statics(lg)
        return _log_into(lg, tracks, observables, casa, modes, track_ids, centreline, head_semi_axes, arrow_length,
                         max_path_segments, max_tracks, detail_tracks)
    finally:
        rec.flush()
        rec.disconnect()


def _wanted_ids(tracks: Tracks, track_ids: Sequence[str] | None) -> list[str]:
    ids = tracks.track_ids
    if track_ids is None:
        return list(ids)
    wanted = [str(t) for t in track_ids]
    missing = [t for t in wanted if t not in set(ids)]
    if missing:
        raise ValueError(f"track ids not in the table: {', '.join(missing)} (have: {', '.join(ids[:10])}"
                         f"{', ...' if len(ids) > 10 else ''})")
    return wanted


def _log_statics(lg: _Logger) -> None:
    rr = lg.rr
    lg.static("/sphere/grid", rr.LineStrips3D(_sphere_grid(), colors=[90, 90, 90], radii=rr.Radius.ui_points(0.5)))
    lg.static("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)


def _log_into(lg: _Logger, tracks: Tracks, observables, casa, modes, track_ids, centreline, head_semi_axes,
              arrow_length, max_path_segments, max_tracks, detail_tracks) -> pd.DataFrame:
    """The tracks' entities into an open recording (below ``lg.prefix``); the report table."""
    ids = _wanted_ids(tracks, track_ids)
    arrow_length = default_arrow_length(tracks) if arrow_length is None else float(arrow_length)
    report = []
    by_id = dict(iter(tracks))
    drawn, detailed, left_out = drawing_plan(ids, max_tracks, detail_tracks)
    obs_rows, casa_rows, mode_rows = _Rows(observables), _Rows(casa), _Rows(modes)
    if len(detailed) < len(drawn):
        overview = _log_population(lg, tracks, drawn, mode_rows=mode_rows)
        chosen = set(detailed)
        report += [{"track_id": tid, "viz_status": overview[tid][0], "n_samples": len(by_id[tid]),
                    "n_drawn": overview[tid][1], "n_oriented": 0, "entities": 2}
                   for tid in drawn if tid not in chosen]
    for tid in detailed:
        rows = by_id[tid]
        before = len(lg.entities)
        try:
            res = _log_one(lg, tid, rows, tracks, obs_rows.get(tid), casa_rows.get(tid), mode_rows.get(tid),
                           arrow_length, max_path_segments, centreline.get(tid), head_semi_axes)
        except Exception as exc:  # a failing track never stops the others; the reason is reported
            res = {"viz_status": f"failed: {type(exc).__name__}: {exc}", "n_drawn": 0, "n_oriented": 0}
        report.append({"track_id": tid, "n_samples": len(rows), "entities": len(set(lg.entities[before:])), **res})
    why = f"left out: the recording draws {len(drawn)} of {len(ids)} tracks (max_tracks={max_tracks})"
    report += [{"track_id": tid, "viz_status": why, "n_samples": len(by_id[tid]), "n_drawn": 0, "n_oriented": 0,
                "entities": 0} for tid in left_out]
    out = pd.DataFrame(report, columns=REPORT_COLUMNS)
    if len(out) > 1:  # report in track order
        order = {tid: i for i, tid in enumerate(ids)}
        out = out.sort_values("track_id", key=lambda c: c.map(order), kind="stable").reset_index(drop=True)
    return out



@dataclass
class RecordingSource:
    """One input of a batch recording (:func:`log_sources`): its tracks and optional result tables.

    ``name`` becomes the entity-path part above the track ids (``/world/NAME/TID/...``,
    ``/plots/psi/NAME/TID/...``, ``/summary/NAME/TID``); the other fields are those of
    :func:`log_tracks`.
    """

    name: str
    tracks: Tracks
    observables: pd.DataFrame | None = None
    casa: pd.DataFrame | None = None
    modes: pd.DataFrame | None = None
    centreline: Mapping[str, np.ndarray] | None = None


def log_sources(sources: Sequence[RecordingSource], path: str | Path, *, arrow_length: float | None = None,
                max_path_segments: int = 64, blueprint: bool = True, max_tracks: int | None = None,
                detail_tracks: int | None = DETAIL_TRACKS, application_id: str = "spermtrack",
                recording_name: str | None = None) -> pd.DataFrame:
    """One rerun recording of several inputs, each below its own entity path (``/world/NAME/TID``).

    Every source is drawn as :func:`log_tracks` draws one table (same entities, prefixed by
    ``name``; its population overview at ``/world/NAME/population``); ``max_tracks`` and
    ``detail_tracks`` apply per source. Sources in seconds and in beats go onto their own
    timelines (``time``, ``beats``).

    Returns
    -------
    DataFrame
        ``source`` (the name), then :data:`REPORT_COLUMNS`, one row per track of every source.
    """
    rr = _rr()
    names = [s.name for s in sources]
    if len(set(names)) != len(names):
        raise ValueError(f"source names must be distinct, got {names}")
    rec = rr.RecordingStream(application_id, recording_id=str(uuid.uuid4()))
    timeline = timeline_name(sources[0].tracks) if sources else "time"
    body = any(s.centreline for s in sources)
    rec.save(str(Path(path)), default_blueprint=default_blueprint(timeline, body_frame=body) if blueprint else None)
    if recording_name:
        rec.send_recording_name(recording_name)
    reports = []
    try:
        _log_statics(_Logger(rec, timeline))
        for s in sources:
            lg = _Logger(rec, timeline_name(s.tracks), prefix=entity_part(s.name) + "/")
            rep = _log_into(lg, s.tracks, s.observables, s.casa, s.modes, None, dict(s.centreline or {}), None,
                            arrow_length, max_path_segments, max_tracks, detail_tracks)
            reports.append(rep.assign(source=s.name)[["source", *REPORT_COLUMNS]])
    finally:
        rec.flush()
        rec.disconnect()
    if not reports:
        return pd.DataFrame(columns=["source", *REPORT_COLUMNS])
    return pd.concat(reports, ignore_index=True)

def _log_population(lg: _Logger, tracks: Tracks, ids: Sequence[str], max_path_points: int = POPULATION_PATH_POINTS,
                    mode_rows: "_Rows | None" = None) -> dict[str, tuple[str, int]]:
    """All ``ids`` in two entities, whatever their number: one ``send_columns`` and one static log.

    ``/world/population/heads``: Points3D over time, every track's head at each instant (colour
    per track; by path mode when ``mode_rows`` has one). ``/world/population/paths``: static
    LineStrips3D, one strip per track, decimated to at most ``max_path_points`` points.
    Returns ``(status, rows drawn)`` per track id.
    """
    rr = lg.rr
    data = tracks.data
    tid = data["track_id"]
    starts = np.flatnonzero(tid.ne(tid.shift()).to_numpy(bool))  # rows of one track are together
    names = [str(t) for t in tid.iloc[starts]]
    counts = np.diff(np.r_[starts, len(tid)])
    track_of_row = np.repeat(np.arange(len(starts)), counts)
    where = {t: k for k, t in enumerate(names)}
    chosen = np.array([where[str(t)] for t in ids], dtype=int)
    pos = np.asarray(Tracks.positions(data), float)
    if len(pos) and np.isnan(pos[:, 2]).all():
        pos[:, 2] = 0.0
    t = data["t"].to_numpy(float)
    selected = np.zeros(len(starts), bool)
    selected[chosen] = True
    good = np.isfinite(pos).all(axis=1) & np.isfinite(t) & selected[track_of_row]
    n_good = np.bincount(track_of_row[good], minlength=len(starts))
    palette = (np.array(_colormap("tab20")(np.arange(20)))[:, :3] * 255).astype(np.uint8)
    colour = palette[np.arange(len(starts)) % 20]
    if mode_rows is not None:  # one colour per path mode, where known
        for m, c in zip(("SR", "CR", "HR", "TR", "SS", "HL"), palette[::2]):
            hits = [where[str(k)] for k in ids if (r := mode_rows.get(k)) is not None and r.get("mode") == m]
            colour[hits] = c
    if good.any():
        order = np.flatnonzero(good)[np.argsort(t[good], kind="stable")]
        times, per_time = np.unique(t[order], return_counts=True)
        lg.columns(f"/world/{lg.prefix}population/heads", [rr.TimeColumn(lg.timeline, duration=times)],
                   rr.Points3D.columns(positions=pos[order], colors=colour[track_of_row[order]]).partition(per_time))
        strips, strip_colours = [], []
        for k in chosen[n_good[chosen] > 0]:
            rows = np.flatnonzero(good[starts[k]:starts[k] + counts[k]]) + starts[k]
            strips.append(pos[rows[::max(1, -(-len(rows) // max_path_points))]])
            strip_colours.append(colour[k])
        lg.static(f"/world/{lg.prefix}population/paths", rr.LineStrips3D(strips, colors=np.array(strip_colours),
                                                             radii=rr.Radius.ui_points(0.75)))
    out = {}
    for k, name in zip(chosen, ids):
        bad = int(counts[k] - n_good[k])
        if n_good[k] == 0:
            out[name] = ("nothing to draw: no finite positions", 0)
        else:
            note = f"; {bad} rows with non-finite t or position not drawn" if bad else ""
            out[name] = ("ok; overview only (/world/population)" + note, int(n_good[k]))
    return out


def _colormap(name: str):
    from matplotlib import colormaps

    return colormaps[name]


def drawing_plan(ids: Sequence[str], max_tracks: int | None,
                 detail_tracks: int | None = DETAIL_TRACKS) -> tuple[list[str], list[str], list[str]]:
    """``(drawn, detailed, left_out)`` ids of a recording of the tracks ``ids`` (:func:`log_tracks`).

    ``drawn``: at most ``max_tracks``, evenly spaced (:func:`sample_tracks`); ``detailed``: all
    of them while there are at most ``detail_tracks`` (None: no limit), else an evenly spaced
    sample of ``detail_tracks`` (the others are drawn in the population overview only).
    Only the detailed tracks show observables and CASA; the overview colours by path mode, so
    a caller computes each table for these tracks only (``spermtrack view`` does).
    """
    drawn, left_out = sample_tracks(ids, max_tracks)
    detailed = drawn
    if detail_tracks is not None and len(drawn) > detail_tracks:
        detailed = sample_tracks(drawn, detail_tracks)[0] if detail_tracks > 0 else []
    return drawn, detailed, left_out


def sample_tracks(ids: Sequence[str], max_tracks: int | None) -> tuple[list[str], list[str]]:
    """``(drawn, left_out)``: at most ``max_tracks`` ids evenly spaced over ``ids`` (all when None or 0)."""
    ids = list(ids)
    if not max_tracks or len(ids) <= max_tracks:
        return ids, []
    keep = set(np.linspace(0, len(ids) - 1, int(max_tracks)).round().astype(int).tolist())
    return [t for i, t in enumerate(ids) if i in keep], [t for i, t in enumerate(ids) if i not in keep]


def log_simulation(simulation, path: str | Path, tracks: Tracks | None = None, *, beats: float = 3.0,
                   samples_per_beat: int = 50, observables: pd.DataFrame | None = None,
                   casa: pd.DataFrame | None = None, n_points: int = 50, **kwargs) -> pd.DataFrame:
    """Rerun recording of a simulation: track, flagellum and head in the lab and body frames.

    Parameters
    ----------
    simulation : sim.Simulation
    path : str or Path
        Output ``.rrd``.
    tracks : Tracks, optional
        Its track table (``simulation.track_table(...)``, any units, R0, x0); default: a
        dimensionless one (L, beats) of ``beats`` beats at ``samples_per_beat``.
    observables : DataFrame, optional
        Default: the exact observables (precession axis, psi) from the simulation.
    n_points : int
        Centreline points drawn.
    **kwargs
        Passed to :func:`log_tracks`.

    Returns
    -------
    DataFrame
        The report of :func:`log_tracks`.
    """
    if tracks is None:
        df, meta = simulation.track_table(beats=beats, samples_per_beat=samples_per_beat)
        tracks = Tracks(df, meta)
    if len(tracks) != 1:
        raise ValueError(f"log_simulation draws one simulated track, the table has {len(tracks)}")
    tid = tracks.track_ids[0]
    if observables is None:
        observables = exact_observables(tracks)
    cl = simulation_centreline(simulation, tracks, tid, n_points)
    half = simulation_head_semi_axes(simulation, simulation_scale(tracks))
    kwargs.setdefault("arrow_length", 0.1 * simulation_scale(tracks))
    return log_tracks(tracks, path, observables, casa, centreline={tid: cl}, head_semi_axes=half, **kwargs)
