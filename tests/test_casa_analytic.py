"""CASA parameters on analytic paths: straight line, planar sinusoid, helix, frame-rate dependence."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from scipy.special import ellipe

from spermtrack.casa import PARAMETERS, casa, casa_parameters, project

from _casa_helpers import as_tracks, helix, sinusoid, sinusoid_arc_speed, times


@pytest.mark.parametrize("mode", ["default", "opencasa"])
@pytest.mark.parametrize("dim", [2, 3])
def test_straight_line_constant_speed(mode, dim):
    fps, speed = 60.0, 42.0
    direction = np.array([0.6, -0.8, 0.0])[:dim] if dim == 2 else np.array([2.0, -1.0, 2.0]) / 3
    t = times(fps, 1.5)
    p = 3.0 + np.outer(speed * t, direction)
    out = casa_parameters(p, fps, None, mode)
    for key in ["VCL", "VSL", "VAP"]:
        assert out[key] == pytest.approx(speed, rel=1e-12)
    for key in ["LIN", "STR", "WOB"]:
        assert out[key] == pytest.approx(1.0, rel=1e-12)
    assert out["ALH_mean"] == pytest.approx(0.0, abs=1e-9)
    assert out["ALH_max"] == pytest.approx(0.0, abs=1e-9)
    if mode == "default":
        assert out["BCF"] == 0.0


@pytest.mark.parametrize("fps,f", [(500.0, 10.0), (60.0, 12.0), (97.0, 9.0)])
def test_planar_sinusoid_alh_bcf(fps, f):
    amplitude, v, duration = 3.0, 50.0, 2.0
    p = sinusoid(fps, f, v, amplitude, duration)
    out = casa_parameters(p, fps, 1.0 / f)
    # sampled maxima fall at most half a frame from the crest
    alh_tol = 2 * amplitude * (1 - np.cos(np.pi * f / fps)) + 1e-9
    assert out["ALH_max"] == pytest.approx(2 * amplitude, abs=alh_tol)
    assert out["ALH_mean"] == pytest.approx(2 * amplitude, abs=alh_tol)
    assert out["ALH_mean"] <= out["ALH_max"] + 1e-12
    # two crossings per wiggle period (crossings per second), counted over the averaged span
    span = (len(p) - out["window_frames"] - 1) / fps
    assert out["BCF"] == pytest.approx(2 * f, abs=1.0 / span + 1e-9)
    if fps / f == int(fps / f):  # a window of exactly one period removes the wiggle
        assert out["VAP"] == pytest.approx(v, rel=1e-9)
    assert out["VSL"] == pytest.approx(v, abs=2 * amplitude / duration)
    assert out["VCL"] < sinusoid_arc_speed(f, v, amplitude)


def test_sinusoid_in_3d_equals_2d():
    """The same wiggle embedded in a tilted plane in 3D gives the 2D values."""
    p2 = sinusoid()
    basis = Rotation.from_euler("xyz", [30, -50, 70], degrees=True).as_matrix()[:, :2]
    p3 = p2 @ basis.T + [1.0, 2.0, 3.0]
    a, b = casa_parameters(p2, 500.0, 0.1), casa_parameters(p3, 500.0, 0.1)
    for key in PARAMETERS:
        assert b[key] == pytest.approx(a[key], rel=1e-9, abs=1e-9), key


def _helix_case():
    fps, f, v, r = 500.0, 10.0, 50.0, 5.0
    p = helix(fps, f, v, r, duration=1.0, phase=0.3)  # no sample exactly on a crossing
    aw = r * 2 * np.pi * f
    m = aw**2 / (v**2 + aw**2)
    return fps, f, v, r, p, m


def test_helix_3d_closed_form():
    fps, f, v, r, p, m = _helix_case()
    out = casa_parameters(p, fps, 1 / f)
    assert out["VCL"] == pytest.approx(np.hypot(v, r * 2 * np.pi * f), rel=1e-3)  # chord vs arc
    assert out["VSL"] == pytest.approx(v, rel=1e-12)
    assert out["VAP"] == pytest.approx(v, rel=1e-9)
    assert out["ALH_mean"] == pytest.approx(2 * r, rel=1e-9)
    assert out["BCF"] == pytest.approx(2 * f, rel=1e-9)


def test_helix_viewed_along_z_and_x_closed_form_ratios():
    fps, f, v, r, p, m = _helix_case()
    three = casa_parameters(p, fps, 1 / f)
    # along x: the projection is a sinusoid of amplitude r on the axis
    side = casa_parameters(project(p, "x"), fps, 1 / f)
    assert side["VCL"] / three["VCL"] == pytest.approx(2 / np.pi * ellipe(m), rel=2e-4)
    assert side["VSL"] / three["VSL"] == pytest.approx(1.0, rel=1e-12)
    assert side["VAP"] / three["VAP"] == pytest.approx(1.0, rel=1e-9)
    crest = 1 - np.cos(np.pi * f / fps)  # sampled crests fall up to half a frame off
    assert side["ALH_max"] / three["ALH_max"] == pytest.approx(1.0, abs=crest + 1e-9)
    assert side["BCF"] / three["BCF"] == pytest.approx(1.0, abs=1 / (0.9 * 2 * f))
    # along z: a circle about a point that does not move
    top = casa_parameters(project(p, "z"), fps, 1 / f)
    chord = 2 * r * np.sin(np.pi * f / fps)  # exact for the sampled helix; -> sqrt(m) as fps grows
    assert top["VCL"] / three["VCL"] == pytest.approx(chord / np.hypot(chord, v / fps), rel=1e-12)
    assert top["VCL"] / three["VCL"] == pytest.approx(np.sqrt(m), rel=2e-3)
    assert top["VSL"] == 0.0 and top["VAP"] == 0.0 and top["LIN"] == 0.0 and top["WOB"] == 0.0
    assert np.isnan(top["STR"])
    assert top["ALH_mean"] == pytest.approx(2 * r, rel=1e-9)
    assert top["BCF"] == 0.0  # the circle never crosses its centre


def test_helix_table_deviations_and_class_disagreement():
    fps, f, v, r, p, m = _helix_case()
    tr = as_tracks({"h": p}, fps, {"beat_frequency_hz": f})
    top = casa(tr).iloc[0]
    assert top.casa_status == "ok" and top.window_s == pytest.approx(1 / f)
    assert top.VCL_dev == pytest.approx(np.sqrt(m) - 1, rel=2e-3)
    assert top.VAP_dev == -1.0 and top.ALH_mean_dev == pytest.approx(0.0, abs=1e-9)
    assert top.grade_3d == "rapid" and top.grade_2d == "non-progressive" and top.class_disagree
    side = casa(tr, view_axis="x").iloc[0]
    assert side.VCL_dev == pytest.approx(2 / np.pi * ellipe(m) - 1, rel=1e-3)
    assert side.grade_2d == "rapid"
    assert side.hyperactivated_3d == side.hyperactivated_2d
    assert not side.class_disagree
    vec = casa(tr, view_axis=[2.0, 0, 0]).iloc[0]
    assert vec.VCL_2d == pytest.approx(side.VCL_2d, rel=1e-12)


def test_vcl_rises_with_frame_rate_towards_arc_length_speed():
    f, v, amplitude = 10.0, 50.0, 3.0
    arc = sinusoid_arc_speed(f, v, amplitude)
    rates = [40.0 * 2**k for k in range(6)]  # nested samplings: each polygon refines the last
    vcl = [casa_parameters(sinusoid(fps, f, v, amplitude, 1.0), fps, 1 / f)["VCL"] for fps in rates]
    assert np.all(np.diff(vcl) > 0)
    errors = arc - np.array(vcl)
    assert np.all(errors > 0)
    assert errors[-1] / arc < 1e-3
    # chord error is second order in the sampling interval
    assert errors[-2] / errors[-1] == pytest.approx(4.0, rel=0.05)


def _wiggly_track(seed=3):
    rng = np.random.default_rng(seed)
    t = times(200.0, 1.0)
    phi = 2 * np.pi * 8 * t
    p = np.column_stack([40 * t + 2 * np.cos(phi), 3 * np.sin(phi) + 5 * t**2, 10 * t + np.sin(0.5 * phi)])
    return p + rng.normal(scale=0.05, size=p.shape)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), mode=st.sampled_from(["default", "opencasa"]))
def test_rotation_leaves_3d_unchanged_and_2d_changes_only_by_projection(seed, mode):
    p = _wiggly_track()
    R = Rotation.random(random_state=seed)
    shift = np.random.default_rng(seed).normal(scale=100, size=3)
    q = R.apply(p) + shift
    a = casa(as_tracks({"c": p}, 200.0), mode=mode)
    b = casa(as_tracks({"c": q}, 200.0), mode=mode, view_axis=R.apply([0, 0, 1]))
    for key in PARAMETERS:
        assert b[f"{key}_3d"].iloc[0] == pytest.approx(a[f"{key}_3d"].iloc[0], rel=1e-7, abs=1e-9), key
        # the in-plane basis differs by a rotation within the image plane: no effect
        assert b[f"{key}_2d"].iloc[0] == pytest.approx(a[f"{key}_2d"].iloc[0], rel=1e-7, abs=1e-9), key


def test_2d_values_do_change_with_the_viewing_axis():
    p = _wiggly_track()
    tr = as_tracks({"c": p}, 200.0)
    z, x = casa(tr).iloc[0], casa(tr, view_axis="x").iloc[0]
    assert z.VCL_3d == x.VCL_3d
    assert abs(z.VCL_2d - x.VCL_2d) > 0.05 * z.VCL_3d
