"""openCASA compatibility mode: hand-computed values and a loop-by-loop reference of its algorithm."""
import math

import numpy as np
import pytest

from spermtrack.casa import casa_parameters
from spermtrack.casa.geometry import midpoint_normal_distance, segments_intersect, trailing_average

# Hand-made track, fps = 10, w = 4 (openCASA's default). The y pattern repeats every 4 frames with
# zero sum and the x offsets (0.25, 0.5, -0.25, -0.5) too, so every trailing 4-frame mean lies on
# y = 0 at x = j + 1.5 (j = 0..6): the average path is the segment (1.5, 0)-(7.5, 0).
X = np.array([0.25, 1.5, 1.75, 2.5, 4.25, 5.5, 5.75, 6.5, 8.25, 9.5])
Y = np.array([1.0, 2.0, -1.0, -2.0, 1.0, 2.0, -1.0, -2.0, 1.0, 2.0])
FPS = 10.0


def test_hand_computed_track_every_parameter():
    out = casa_parameters(np.column_stack([X, Y]), FPS, None, mode="opencasa")
    assert out["window_frames"] == 4
    # VCL: segment lengths sqrt(41)/4, sqrt(145)/4, 5/4, sqrt(193)/4, repeated; 9 segments in 0.9 s
    vcl = (3 * math.sqrt(41) + 2 * math.sqrt(145) + 10 + 2 * math.sqrt(193)) / 4 / 0.9
    # VSL: (0.25, 1) -> (9.5, 2) = (9.25, 1): sqrt(1385)/4 in 0.9 s
    vsl = math.sqrt(1385) / 4 / 0.9
    # VAP: 7 average points, length 6 in 0.6 s
    vap = 10.0
    assert out["VCL"] == pytest.approx(vcl, rel=1e-12)
    assert out["VSL"] == pytest.approx(vsl, rel=1e-12)
    assert out["VAP"] == pytest.approx(vap, rel=1e-12)
    assert out["LIN"] == pytest.approx(vsl / vcl, rel=1e-12)
    assert out["STR"] == pytest.approx(vsl / vap, rel=1e-12)
    assert out["WOB"] == pytest.approx(vap / vcl, rel=1e-12)
    # Risers: the normal at the midpoint (j + 2, 0) of average segment j is the line x = j + 2; it
    # meets raw segment 2, 3, 3, 4, 6, 7 (j = 0..5) at |y| = 4/3, 8/7, 4/7, 8/5, 4/3, 8/7. The only
    # strict local maximum of that sequence is 8/5, so ALH_mean = ALH_max = 2 * 8/5.
    assert out["ALH_mean"] == pytest.approx(3.2, rel=1e-12)
    assert out["ALH_max"] == pytest.approx(3.2, rel=1e-12)
    # BCF: raw segments 1, 3, 5 cross y = 0 at x = 5/3, 11/3, 17/3 (inside [1.5, 7.5]); segment 7
    # crosses at x = 23/3 > 7.5. 3 crossings * fps / (7 - 1) = 5 per second.
    assert out["BCF"] == pytest.approx(5.0, rel=1e-12)


def _java_riser_distance(p1, p2, q1, q2):
    """openCASA's distanceBetweenSegments, branch for branch (slope-intercept form), as a loop reference."""
    def orientation(v):
        if v[0] == 0:
            return "vertical" if v[1] != 0 else "point"
        return "horizontal" if v[1] == 0 else "oblique"

    vp, vq = p2 - p1, q2 - q1
    op, oq = orientation(vp), orientation(vq)
    if "point" in (op, oq) or {op, oq} == {"vertical", "horizontal"}:
        return 0.0
    mp = np_ = mq = nq = 0.0
    if op != "vertical":
        mp = vp[1] / vp[0]
        np_ = p2[1] - mp * p2[0]
    qm = (q1 + q2) / 2
    if oq != "horizontal":
        mq = -vq[0] / vq[1]
        nq = qm[1] - mq * qm[0]
    if op == "vertical" and oq == "oblique":
        xi = p1[0]
        yi = mq * xi + nq
    elif op == "oblique" and oq == "horizontal":
        xi = qm[0]
        yi = mp * xi + np_
    else:
        if mp == mq:
            return 0.0
        xi = (nq - np_) / (mp - mq)
        yi = mp * xi + np_
    inside = (min(p1[0], p2[0]) <= xi <= max(p1[0], p2[0])) and (min(p1[1], p2[1]) <= yi <= max(p1[1], p2[1]))
    return math.hypot(xi - qm[0], yi - qm[1]) if inside else 0.0


def _relative_ccw(a, b, c):
    """java.awt.geom.Line2D.relativeCCW: side of point c w.r.t. segment a-b (0: on the segment)."""
    x2, y2 = b - a
    px, py = c - a
    ccw = px * y2 - py * x2
    if ccw == 0.0:
        ccw = px * x2 + py * y2
        if ccw > 0.0:
            px, py = px - x2, py - y2
            ccw = px * x2 + py * y2
            if ccw < 0.0:
                ccw = 0.0
    return int(ccw > 0) - int(ccw < 0)


def _java_lines_intersect(a0, a1, b0, b1):
    return (_relative_ccw(a0, a1, b0) * _relative_ccw(a0, a1, b1) <= 0
            and _relative_ccw(b0, b1, a0) * _relative_ccw(b0, b1, a1) <= 0)


def _java_reference(p, w, fps):
    avg = [p[j:j + w].mean(axis=0) for j in range(len(p) - w + 1)]
    risers = []
    for j in range(len(avg) - 1):
        best = 999999.0
        for k in range(j, j + w - 1):
            d = _java_riser_distance(p[k], p[k + 1], avg[j], avg[j + 1])
            if 0 < d < best:
                best = d
        risers.append(best)
    peaks = [risers[j + 1] for j in range(len(avg) - 3)
             if max(risers[j], risers[j + 1], risers[j + 2]) < 999999
             and risers[j + 1] > risers[j] and risers[j + 1] > risers[j + 2]]
    alh = (2 * sum(peaks) / len(peaks), 2 * max(peaks)) if peaks else (0.0, 0.0)
    hits = 0
    for i in range(len(p) - 1):
        for j in range(len(avg) - 1):
            if _java_lines_intersect(p[i], p[i + 1], avg[j], avg[j + 1]):
                hits += 1
                break
    return alh, hits * fps / (len(avg) - 1)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("w", [3, 4, 7])
def test_vectorised_opencasa_matches_loop_reference(seed, w):
    rng = np.random.default_rng(seed)
    t = np.arange(60) / 30.0
    p = np.column_stack([20 * t + rng.normal(0, 0.3, t.size), 2 * np.sin(2 * np.pi * 5 * t) + rng.normal(0, 0.3, t.size)])
    out = casa_parameters(p, 30.0, w / 30.0, mode="opencasa")
    (alh_mean, alh_max), bcf = _java_reference(p, w, 30.0)
    assert alh_max > 0 and bcf > 0
    assert out["ALH_mean"] == pytest.approx(alh_mean, rel=1e-10)
    assert out["ALH_max"] == pytest.approx(alh_max, rel=1e-10)
    assert out["BCF"] == pytest.approx(bcf, rel=1e-12)
    assert out["VAP"] == pytest.approx(np.linalg.norm(np.diff(trailing_average(p, w), axis=0), axis=1).sum() * 30.0 / (len(p) - w), rel=1e-12)


def test_bcf_counts_crossings_far_along_the_track():
    """A looping path (prolate cycloid, curvature of one sign: no local crossings) crosses the
    average path only where a loop closes, on segments far apart in time: 4 raw segments."""
    s = np.linspace(0, 6 * np.pi, 120)
    p = np.column_stack([s - 3 * np.sin(s), -3 * np.cos(s)])
    out = casa_parameters(p, 30.0, 4 / 30.0, mode="opencasa")
    assert out["BCF"] == pytest.approx(_java_reference(p, 4, 30.0)[1], rel=1e-12)
    assert out["BCF"] == pytest.approx(4 * 30.0 / (len(p) - 4), rel=1e-12)


def test_no_integer_truncation_scale_covariance():
    """openCASA truncates positions to int before averaging; here scaling the track scales every
    length-based parameter exactly and leaves ratios and BCF alone (truncation would not)."""
    p = np.column_stack([X, Y])
    a = casa_parameters(p, FPS, None, mode="opencasa")
    b = casa_parameters(0.37 * p, FPS, None, mode="opencasa")
    for key in ["VCL", "VSL", "VAP", "ALH_mean", "ALH_max"]:
        assert b[key] == pytest.approx(0.37 * a[key], rel=1e-12), key
    for key in ["LIN", "STR", "WOB", "BCF"]:
        assert b[key] == pytest.approx(a[key], rel=1e-12), key


def test_riser_in_axis_parallel_case_that_opencasa_drops():
    # horizontal raw segment above a horizontal average segment: the slope form gives 0 (no riser)
    p0, p1 = np.array([0.0, 1.0]), np.array([2.0, 1.0])
    q0, q1 = np.array([0.5, 0.0]), np.array([1.5, 0.0])
    assert _java_riser_distance(p0, p1, q0, q1) == 0.0
    assert midpoint_normal_distance(p0, p1, q0, q1) == pytest.approx(1.0)
    # the normal misses the raw segment: NaN (openCASA: 0, not a riser either)
    assert np.isnan(midpoint_normal_distance(p0 + 5, p1 + 5, q0, q1))


def test_segments_intersect_touching_and_collinear():
    a0, a1 = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    rng = np.random.default_rng(7)
    for pts in rng.integers(0, 4, size=(400, 4, 2)).astype(float):  # many touching/collinear cases
        if np.all(pts[0] == pts[1]) and np.all(pts[2] == pts[3]):
            continue  # Line2D: two zero-length segments always meet (checked below)
        assert bool(segments_intersect(*pts)) == _java_lines_intersect(*pts), pts
    # a still raw frame against a repeated average point is a "crossing" in openCASA; not here
    p, q = np.array([5.0, 5.0]), np.array([0.0, 3.0])
    assert _java_lines_intersect(p, p, q, q)
    assert not segments_intersect(p, p, q, q)
    assert segments_intersect(p, p, p, p)
    assert segments_intersect(a0, a1, np.array([0.0, 1.0]), np.array([1.0, 0.0]))
    assert segments_intersect(a0, a1, np.array([1.0, 1.0]), np.array([2.0, 0.0]))  # touch
    assert segments_intersect(a0, a1, np.array([0.5, 0.5]), np.array([2.0, 2.0]))  # collinear overlap
    assert not segments_intersect(a0, a1, np.array([1.5, 1.5]), np.array([2.0, 2.0]))
    assert not segments_intersect(a0, a1, np.array([0.0, 1.0]), np.array([0.4, 0.6]))


def test_opencasa_3d_generalises_2d():
    """A planar track in 3D gives the 2D riser ALH; VAP is the averaged track's VCL in both."""
    p2 = np.column_stack([X, Y])
    p3 = np.column_stack([X, Y, np.zeros_like(X)]) @ np.array([[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]])
    a, b = casa_parameters(p2, FPS, None, mode="opencasa"), casa_parameters(p3, FPS, None, mode="opencasa")
    for key in ["VCL", "VSL", "VAP", "ALH_mean", "ALH_max"]:
        assert b[key] == pytest.approx(a[key], rel=1e-12), key


def test_opencasa_window_is_frames():
    p = np.column_stack([X, Y])
    with pytest.raises(ValueError, match="at least 2"):
        casa_parameters(p, FPS, 0.05, mode="opencasa")
    assert casa_parameters(p, FPS, 0.3, mode="opencasa")["window_frames"] == 3
