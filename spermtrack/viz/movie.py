"""MP4 movies of a swimmer: lab frame and body frame side by side (OpenCV).

Frames are drawn directly with OpenCV (orthographic projection of the centreline, the head
ellipsoid and the directors onto a camera plane, anti-aliased lines) -- about a millisecond
per frame, much faster than matplotlib -- and written with ``cv2.VideoWriter`` (``mp4v``).

Left panel, lab frame: the flagellum, the head and its directors, the head path so far
(colour = time) and a small x y z triad; the camera follows the head unless ``follow=False``.
Right panel, body frame: the same cell seen in its own frame xi1 xi2 xi3 (head fixed), where
only the beat remains.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

#: BGR colours (OpenCV order): xi1 red, xi2 green, xi3 blue; x y z the same.
AXIS_BGR = [(28, 26, 228), (74, 175, 77), (184, 126, 55)]
FLAGELLUM_BGR = (40, 40, 40)
HEAD_BGR = (200, 140, 190)
BACKGROUND_BGR = (250, 250, 250)
TEXT_BGR = (30, 30, 30)


def camera(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Orthographic camera: rotation matrix whose rows are image-right, image-up, towards the viewer.

    The eye sits at azimuth ``azimuth_deg`` about the vertical (z of the frame drawn) and
    ``elevation_deg`` above the horizontal plane. (0, 0) looks along +y with x to the right
    and z up; positive elevation looks down on the x-y plane. right x up points at the viewer,
    so the image is not mirrored.
    """
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    forward = -np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)  # elevation is kept inside (-90, 90) by the caller
    up = np.cross(right, forward)
    return np.vstack([right, up, -forward])


def ellipsoid_points(semi_axes: Sequence[float], n: int = 24) -> np.ndarray:
    """``(n*n, 3)`` points on an ellipsoid surface with the given semi-axes (body frame)."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n))
    pts = np.column_stack([np.cos(u).ravel() * np.sin(v).ravel(), np.sin(u).ravel() * np.sin(v).ravel(),
                           np.cos(v).ravel()])
    return pts * np.asarray(semi_axes, float)


class _Panel:
    """Maps 3D points to pixels of one panel (orthographic, fixed scale)."""

    def __init__(self, origin_px: tuple[int, int], size_px: tuple[int, int], cam: np.ndarray,
                 centre: np.ndarray, half_width: float):
        self.ox, self.oy = origin_px
        self.w, self.h = size_px
        self.cam = cam
        self.centre = np.asarray(centre, float)
        self.scale = 0.5 * min(self.w, self.h) / max(half_width, 1e-12)  # pixels per length unit

    def project(self, pts: np.ndarray, centre: np.ndarray | None = None) -> np.ndarray:
        c = self.centre if centre is None else centre
        q = (np.asarray(pts, float) - c) @ self.cam.T
        px = self.ox + self.w / 2 + self.scale * q[..., 0]
        py = self.oy + self.h / 2 - self.scale * q[..., 1]
        return np.stack([px, py], axis=-1)


def _poly(img, pts2d: np.ndarray, colour, thickness: int) -> None:
    import cv2

    p = np.round(pts2d * 16).astype(np.int32).reshape(-1, 1, 2)  # 4 fractional bits: smooth lines
    cv2.polylines(img, [p], False, colour, thickness, cv2.LINE_AA, shift=4)


def _arrow(img, a: np.ndarray, b: np.ndarray, colour, thickness: int = 2) -> None:
    import cv2

    cv2.arrowedLine(img, tuple(int(v) for v in np.round(a)), tuple(int(v) for v in np.round(b)), colour,
                    thickness, cv2.LINE_AA, tipLength=0.25)


def _head(img, pts2d: np.ndarray, colour) -> None:
    import cv2

    hull = cv2.convexHull(np.round(pts2d * 16).astype(np.int32))  # an ellipsoid projects to its hull
    cv2.fillConvexPoly(img, hull, colour, cv2.LINE_AA, shift=4)
    cv2.polylines(img, [hull], True, (90, 60, 90), 1, cv2.LINE_AA, shift=4)


def render_frame(i: int, centrelines: np.ndarray, head_positions: np.ndarray, rotations: Rotation, *,
                 lab: _Panel, body: _Panel, size: tuple[int, int], head_surface: np.ndarray | None,
                 arrow_length: float, follow: bool, trail_colours: np.ndarray, label: str) -> np.ndarray:
    """Draw frame ``i`` (BGR uint8 array ``(height, width, 3)``); see :func:`write_swimmer_movie`."""
    import cv2

    w, h = size
    img = np.full((h, w, 3), BACKGROUND_BGR, np.uint8)
    cv2.line(img, (w // 2, 0), (w // 2, h), (200, 200, 200), 1)
    x0 = head_positions[i]
    R = rotations[i]
    m = R.as_matrix()
    centre = x0 if follow else None

    # --- lab frame ---------------------------------------------------------------------------
    trail = lab.project(head_positions[: i + 1], centre)
    if len(trail) > 1:
        # colour = time: draw the trail in pieces of one colour each
        k = max(1, len(trail) // 64)
        for a in range(0, len(trail) - 1, k):
            _poly(img, trail[a:a + k + 1], tuple(int(c) for c in trail_colours[a]), 1)
    _poly(img, lab.project(centrelines[i], centre), FLAGELLUM_BGR, 2)
    if head_surface is not None:
        _head(img, lab.project(x0 + head_surface @ m.T, centre), HEAD_BGR)
    o = lab.project(x0, centre)
    for j in range(3):
        _arrow(img, o, lab.project(x0 + arrow_length * m[:, j], centre), AXIS_BGR[j])
    # lab axes triad, bottom-left
    base = np.array([lab.ox + 40.0, lab.oy + lab.h - 40.0])
    for j, name in enumerate("xyz"):
        d = lab.cam @ np.eye(3)[j]
        tip = base + 28 * np.array([d[0], -d[1]])
        _arrow(img, base, tip, AXIS_BGR[j], 1)
        cv2.putText(img, name, tuple(int(v) for v in tip + 3), cv2.FONT_HERSHEY_SIMPLEX, 0.4, AXIS_BGR[j], 1, cv2.LINE_AA)

    # --- body frame --------------------------------------------------------------------------
    xi = (centrelines[i] - x0) @ m  # body coordinates: xi = R^T (x - x0)
    _poly(img, body.project(xi), FLAGELLUM_BGR, 2)
    if head_surface is not None:
        _head(img, body.project(head_surface), HEAD_BGR)
    ob = body.project(np.zeros(3))
    for j, name in enumerate(("xi1", "xi2", "xi3")):
        tip = body.project(arrow_length * np.eye(3)[j])
        _arrow(img, ob, tip, AXIS_BGR[j])
        cv2.putText(img, name, tuple(int(v) for v in tip + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, AXIS_BGR[j], 1, cv2.LINE_AA)

    cv2.putText(img, "lab frame", (12, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, TEXT_BGR, 1, cv2.LINE_AA)
    cv2.putText(img, "body frame", (w // 2 + 12, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, TEXT_BGR, 1, cv2.LINE_AA)
    cv2.putText(img, label, (12, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT_BGR, 1, cv2.LINE_AA)
    return img


def write_swimmer_movie(path: str | Path, centrelines: np.ndarray, head_positions: np.ndarray,
                        rotations: Rotation, times: np.ndarray | None = None, *, fps: float = 25.0,
                        size: tuple[int, int] = (1280, 640), head_semi_axes: Sequence[float] | None = None,
                        arrow_length: float | None = None, follow: bool = True,
                        lab_view: tuple[float, float] = (-60.0, 20.0),
                        body_view: tuple[float, float] = (0.0, 20.0), time_unit: str = "beats",
                        title: str = "") -> dict:
    """Write an MP4 of a swimmer, lab frame (left) and body frame (right) side by side.

    Parameters
    ----------
    path : str or Path
        Output file (``.mp4``; codec ``mp4v``).
    centrelines : array (n, P, 3)
        Lab-frame flagellum centreline per frame, any length unit (L or um).
    head_positions : array (n, 3)
        Head centre per frame (same unit).
    rotations : Rotation (n)
        Body -> lab orientation per frame (columns xi1, xi2, xi3).
    times : array (n,), optional
        Time per frame, printed on the movie (``time_unit``).
    fps : float
        Frames per second of the movie (playback speed, not the sampling of the data).
    size : (width, height)
        Pixels; the width is split between the two panels. Both must be even (codec).
    head_semi_axes : (a1, a2, a3), optional
        Head ellipsoid semi-axes along xi1, xi2, xi3 (same length unit); None: no head drawn.
    arrow_length : float, optional
        Length of the director arrows (default: a quarter of the flagellum length).
    follow : bool
        The lab camera follows the head (else it frames the whole path).
    lab_view, body_view : (azimuth_deg, elevation_deg)
        Camera directions (:func:`camera`); the body view looks at the xi1-xi3 beat plane from
        slightly above by default, xi3 (towards the flagellum) to the right.

    Returns
    -------
    dict
        ``path, frames, width, height, fps``.
    """
    import cv2

    cl = np.asarray(centrelines, float)
    x = np.asarray(head_positions, float)
    n = len(x)
    if cl.ndim != 3 or cl.shape[0] != n or cl.shape[2] != 3:
        raise ValueError(f"centrelines must have shape (n={n}, P, 3), got {cl.shape}")
    if len(rotations) != n:
        raise ValueError(f"rotations has {len(rotations)} entries, head_positions {n}")
    if n == 0:
        raise ValueError("nothing to draw: no frames")
    if not (np.isfinite(cl).all() and np.isfinite(x).all()):
        raise ValueError("centrelines and head positions must be finite")
    for name, (_, el) in (("lab_view", lab_view), ("body_view", body_view)):
        if not -90 < el < 90:
            raise ValueError(f"{name} elevation must be within (-90, 90) degrees, got {el}")
    w, h = (int(size[0]) // 4) * 4, (int(size[1]) // 2) * 2
    half = w // 2
    xi = np.einsum("nji,npj->npi", rotations.as_matrix(), cl - x[:, None, :])
    length = float(np.nanmax(np.linalg.norm(xi, axis=-1)))  # ~ flagellum length + a3
    arrow_length = 0.25 * length if arrow_length is None else float(arrow_length)
    head = None if head_semi_axes is None else ellipsoid_points(head_semi_axes)

    lab_cam = camera(*lab_view)
    if follow:
        lab = _Panel((0, 0), (half, h), lab_cam, x[0], 1.3 * length)
    else:
        pts = np.concatenate([cl.reshape(-1, 3), x])
        q = (pts - pts.mean(axis=0)) @ lab_cam.T
        extent = float(np.max(np.abs(q[:, :2]))) if len(q) else 1.0
        lab = _Panel((0, 0), (half, h), lab_cam, pts.mean(axis=0), 1.05 * extent)
    # body frame: xi3 to the right, xi1 up -> camera right = xi3, up = xi1 (then tilted by body_view)
    # (xi3, -xi2, xi1) -> camera-world (x, y, z): a proper rotation, so the image is not mirrored
    body_cam = camera(*body_view) @ np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], float)
    centre_b = 0.5 * (xi.reshape(-1, 3).max(axis=0) + xi.reshape(-1, 3).min(axis=0))
    body = _Panel((half, 0), (half, h), body_cam, centre_b, 0.6 * length)

    from matplotlib import colormaps

    u = np.linspace(0, 1, n)
    trail_colours = (colormaps["viridis"](u)[:, [2, 1, 0]] * 255).astype(np.uint8)  # RGB -> BGR

    path = Path(path)
    fourcc = cv2.VideoWriter_fourcc(*"mp4v")  # type: ignore[attr-defined]  # in OpenCV, missing from its stubs
    writer = cv2.VideoWriter(str(path), fourcc, float(fps), (w, h))
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV could not open an mp4v video writer")
    try:
        for i in range(n):
            label = title
            if times is not None:
                label = f"{title}  t = {times[i]:.3f} {time_unit}".strip()
            writer.write(render_frame(i, cl, x, rotations, lab=lab, body=body, size=(w, h), head_surface=head,
                                      arrow_length=arrow_length, follow=follow, trail_colours=trail_colours,
                                      label=label))
    finally:
        writer.release()
    return {"path": str(path), "frames": n, "width": w, "height": h, "fps": float(fps)}


def movie_from_simulation(simulation, path: str | Path, tracks=None, *, beats: float = 2.0,
                          frames_per_beat: int = 40, every: int = 1, fps: float = 25.0, n_points: int = 50,
                          **kwargs) -> dict:
    """MP4 of a :class:`sim.Simulation`, lab and body frames side by side.

    Parameters
    ----------
    simulation : sim.Simulation
    path : str or Path
        Output ``.mp4``.
    tracks : Tracks, optional
        The simulation's track table (any units, R0, x0; one track): one frame per row (every
        ``every``-th row). Default: a dimensionless table of ``beats`` beats at
        ``frames_per_beat``.
    fps : float
        Playback frames per second.
    n_points : int
        Centreline points drawn.
    **kwargs
        Passed to :func:`write_swimmer_movie`.
    """
    from ..orientation import track_rotations
    from ..tracks import Tracks
    from .simulation import simulation_centreline, simulation_head_semi_axes, simulation_scale

    if tracks is None:
        df, meta = simulation.track_table(beats=beats, samples_per_beat=frames_per_beat)
        tracks = Tracks(df, meta)
    if len(tracks) != 1:
        raise ValueError(f"a movie shows one simulated track, the table has {len(tracks)}")
    every = max(1, int(every))
    rows = tracks.data.iloc[::every]
    sub = Tracks(rows, tracks.meta)
    cl = simulation_centreline(simulation, sub, n_points=n_points)
    rot = track_rotations(rows)
    if rot is None:
        raise ValueError("the simulated track table has no orientation columns")
    kwargs.setdefault("head_semi_axes", simulation_head_semi_axes(simulation, simulation_scale(tracks)))
    kwargs.setdefault("title", str(getattr(getattr(simulation, "waveform", None), "name", "") or ""))
    kwargs.setdefault("time_unit", "beats" if tracks.time_unit == "beat" else "s")
    return write_swimmer_movie(path, cl, Tracks.positions(rows), rot, rows["t"].to_numpy(float), fps=fps, **kwargs)
