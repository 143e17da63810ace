"""Rerun recordings (``.rrd``) of tracks and simulations (SPEC s8).

Everything is sent with rerun's columnar API (:func:`rerun.send_columns`): one call per
entity and track, whatever the number of samples, so a 100 000-sample track logs in well
under a second. The recording goes to a file; no viewer or network is needed. Open it with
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

Timelines: ``time`` (seconds; for dimensionless tracks ``beats``, the time in beat cycles,
shown by the viewer as a duration) and ``sample`` (row number within the track).
"""
from __future__ import annotations

import uuid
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

    spatial = [rrb.Spatial3DView(origin="/world", name="lab frame")]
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
    main = rrb.Horizontal(rrb.Vertical(*spatial), rrb.Vertical(*right, row_shares=[2, 1, 1, 1]),
                          column_shares=[3, 2], name="spermtrack")
    if summary:
        main = rrb.Tabs(main, rrb.TextDocumentView(origin="/summary", name="summary"))
    return rrb.Blueprint(main, collapse_panels=False)


def _row(table: pd.DataFrame | None, track_id: str) -> pd.Series | None:
    if table is None or len(table) == 0 or "track_id" not in table.columns:
        return None
    hit = table[table["track_id"].astype(str) == str(track_id)]
    return None if hit.empty else hit.iloc[0]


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
    n = [_finite(obs_row, c) for c in ("nx", "ny", "nz")]
    if any(v is None for v in n):
        return None
    n = np.asarray(n)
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

    def __init__(self, rec, timeline: str):
        self.rr = _rr()
        self.rec = rec
        self.timeline = timeline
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
    ep = entity_part(tid)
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
    if n_oriented:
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
            # SPEC s4: n oriented so that psi3 < 90 deg (only for display; the table is not changed)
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
               max_path_segments: int = 512, blueprint: bool = True,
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

    Returns
    -------
    DataFrame
        One row per logged track: ``track_id, viz_status`` ("ok" or the reason/notes),
        ``n_samples, n_drawn`` (rows with finite position), ``n_oriented`` (rows with an
        orientation), ``entities`` (number of entity paths written).
    """
    rr = _rr()
    path = Path(path)
    ids = tracks.track_ids
    if track_ids is not None:
        wanted = [str(t) for t in track_ids]
        missing = [t for t in wanted if t not in set(ids)]
        if missing:
            raise ValueError(f"track ids not in the table: {', '.join(missing)} (have: {', '.join(ids[:10])}"
                             f"{', ...' if len(ids) > 10 else ''})")
        ids = wanted
    centreline = dict(centreline or {})
    timeline = timeline_name(tracks)
    arrow_length = default_arrow_length(tracks) if arrow_length is None else float(arrow_length)

    rec = rr.RecordingStream(application_id, recording_id=str(uuid.uuid4()))
    bp = default_blueprint(timeline, body_frame=bool(centreline)) if blueprint else None
    rec.save(str(path), default_blueprint=bp)
    if recording_name:
        rec.send_recording_name(recording_name)
    lg = _Logger(rec, timeline)
    lg.static("/sphere/grid", rr.LineStrips3D(_sphere_grid(), colors=[90, 90, 90], radii=rr.Radius.ui_points(0.5)))
    lg.static("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
    report = []
    by_id = dict(iter(tracks))
    try:
        for tid in ids:
            rows = by_id[tid]
            before = len(lg.entities)
            try:
                res = _log_one(lg, tid, rows, tracks, _row(observables, tid), _row(casa, tid), _row(modes, tid),
                               arrow_length,
                               max_path_segments, centreline.get(tid), head_semi_axes)
            except Exception as exc:  # a failing track never stops the others; the reason is reported
                res = {"viz_status": f"failed: {type(exc).__name__}: {exc}", "n_drawn": 0, "n_oriented": 0}
            report.append({"track_id": tid, "n_samples": len(rows), "entities": len(set(lg.entities[before:])), **res})
    finally:
        rec.flush()
        rec.disconnect()
    return pd.DataFrame(report, columns=REPORT_COLUMNS)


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
