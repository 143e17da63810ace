"""MP4 movies: written with OpenCV, read back with cv2.VideoCapture; frames obey the geometry."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spermtrack.viz import write_swimmer_movie
from spermtrack.viz.movie import _Panel, camera

A3 = 2.0 / 45
HEAD = (1.6 / 45, 1.0 / 45, A3)


def swimmer(n: int = 24, rigid: bool = False):
    """Lab-frame centrelines of an xyz-model-like beat on a precessing, advancing head (L, beats)."""
    t = np.arange(n) / 12.0
    phase = 2 * np.pi * t
    s = np.linspace(0, 1, 40)
    rot = Rotation.from_rotvec(np.outer(0.4 * phase, [0, 0, 1])) * Rotation.from_euler("y", 60, degrees=True)
    x = np.column_stack([0.05 * np.cos(0.4 * phase), 0.05 * np.sin(0.4 * phase), -0.1 * t])
    ph = np.zeros_like(phase) if rigid else phase
    body = np.stack([0.2 * s * np.cos(2 * np.pi * s - p) for p in ph]), \
        np.stack([-0.5 * 0.2 * s * np.sin(2 * np.pi * s - p) for p in ph]), np.broadcast_to(A3 + s, (n, len(s)))
    body = np.stack(body, axis=-1)
    lab = x[:, None, :] + np.einsum("nij,npj->npi", rot.as_matrix(), body)
    return t, lab, x, rot


def test_movie_opens_with_expected_frames_and_size(tmp_path):
    t, cl, x, rot = swimmer(24)
    out = write_swimmer_movie(tmp_path / "m.mp4", cl, x, rot, t, fps=12, size=(640, 320), head_semi_axes=HEAD)
    assert out["frames"] == 24 and (out["width"], out["height"]) == (640, 320)
    cap = cv2.VideoCapture(str(tmp_path / "m.mp4"))
    assert cap.isOpened()
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 24
    assert (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (640, 320)
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(12)
    frames = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames += 1
        assert frame.shape == (320, 640, 3)
        assert frame.std() > 5  # something is drawn on the background
    cap.release()
    assert frames == 24


def _frames(monkeypatch, t, cl, x, rot, **kw):
    """Render all frames without the codec (exact pixels)."""
    captured = []

    class Writer:
        def __init__(self, *args):
            pass

        def isOpened(self):
            return True

        def write(self, img):
            captured.append(img.copy())

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoWriter", Writer)
    write_swimmer_movie("unused.mp4", cl, x, rot, None, size=(640, 320), head_semi_axes=HEAD, **kw)
    return captured


def test_body_panel_of_a_rigid_swimmer_does_not_change(monkeypatch):
    # a rigid shape carried along by any rigid motion looks the same in its own body frame
    t, cl, x, rot = swimmer(12, rigid=True)
    frames = _frames(monkeypatch, t, cl, x, rot, follow=False)
    body = [f[:, 320:] for f in frames]
    lab = [f[:, :320] for f in frames]
    assert all(np.array_equal(body[0], b) for b in body[1:])
    assert not all(np.array_equal(lab[0], a) for a in lab[1:])


def test_body_panel_shows_the_beat(monkeypatch):
    t, cl, x, rot = swimmer(12, rigid=False)
    frames = _frames(monkeypatch, t, cl, x, rot)
    assert not np.array_equal(frames[0][:, 320:], frames[3][:, 320:])


def test_camera_is_a_proper_rotation_with_the_documented_axes():
    for az, el in [(0, 0), (-60, 20), (135, -45)]:
        c = camera(az, el)
        np.testing.assert_allclose(c @ c.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(c) == pytest.approx(1.0)  # no mirror image
    np.testing.assert_allclose(camera(0, 0), [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-12)
    # elevation looks down: the z axis tilts towards the viewer, its image still points up
    assert camera(0, 30)[1] @ [0, 0, 1] == pytest.approx(np.cos(np.radians(30)))


def test_projection_scale_and_centre():
    p = _Panel((100, 0), (200, 100), camera(0, 0), np.zeros(3), half_width=2.0)
    # 2 length units = 50 px (half of the 100 px short side); image y grows downwards
    np.testing.assert_allclose(p.project(np.array([[0, 0, 0], [2.0, 0, 0], [0, 0, 2.0]])),
                               [[200, 50], [250, 50], [200, 0]])


def test_bad_input_is_refused(tmp_path):
    t, cl, x, rot = swimmer(6)
    with pytest.raises(ValueError, match="centrelines must have shape"):
        write_swimmer_movie(tmp_path / "a.mp4", cl[:5], x, rot)
    with pytest.raises(ValueError, match="finite"):
        bad = cl.copy()
        bad[2, 3] = np.nan
        write_swimmer_movie(tmp_path / "a.mp4", bad, x, rot)
    with pytest.raises(ValueError, match="elevation"):
        write_swimmer_movie(tmp_path / "a.mp4", cl, x, rot, lab_view=(0, 90))
