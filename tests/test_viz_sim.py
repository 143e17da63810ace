"""Recordings and movies of a real simulation: the flagellum, head and psi agree with the simulator."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

import sim
from spermtrack import Tracks
from spermtrack.viz import log_simulation, movie_from_simulation, read_rrd
from spermtrack.viz.simulation import simulation_centreline

SAMPLES_PER_BEAT = 40


@pytest.fixture(scope="module")
def simulation():
    return sim.simulate(sim.XYZWaveform(k=2 * np.pi, B=0.2, alpha=0.5))


@pytest.fixture(scope="module")
def dimensional(simulation):
    """The swimmer in um and s, turned and shifted (what `spermtrack simulate --length-um --beat-hz` writes)."""
    from scipy.spatial.transform import Rotation

    df, meta = simulation.track_table(beats=2, samples_per_beat=SAMPLES_PER_BEAT, length_um=45.0, beat_hz=20.0,
                                      R0=Rotation.from_rotvec([0.4, -0.2, 1.0]), x0=[10.0, -3.0, 5.0])
    return Tracks(df, meta)


def test_centreline_is_attached_at_the_head_in_the_tables_frame(simulation, dimensional):
    rows = dimensional.track("sim")
    cl = simulation_centreline(simulation, dimensional)
    assert cl.shape == (len(rows), 50, 3)
    pos = Tracks.positions(rows)
    rot = dimensional.rotations(rows)
    # body frame: the junction is at (0, 0, a3) and the shape is the waveform's own
    body = np.einsum("nji,npj->npi", rot.as_matrix(), cl - pos[:, None, :])
    a3_um = 45.0 * simulation.head.a3
    np.testing.assert_allclose(body[:, 0], np.tile([0, 0, a3_um], (len(rows), 1)), atol=1e-9)
    phase = 2 * np.pi * 20.0 * rows["t"].to_numpy()
    s = np.linspace(0, 1, 50)
    for i in (0, 13, 57):
        shape = 45.0 * (simulation.waveform.centreline(s, phase[i] % (2 * np.pi)) + [0, 0, simulation.head.a3])
        np.testing.assert_allclose(body[i], shape, atol=1e-9)


def test_recording_of_a_simulation(tmp_path, simulation, dimensional):
    report = log_simulation(simulation, tmp_path / "sim.rrd", dimensional)
    assert report.viz_status.iloc[0] == "ok"
    rec = read_rrd(tmp_path / "sim.rrd")
    n = len(dimensional.data)
    for e in ("/world/sim/flagellum", "/body/sim/flagellum", "/world/sim/head_surface", "/world/sim/head",
              "/plots/psi/sim/psi1"):
        assert len(rec[e]) == n, e
    np.testing.assert_allclose(rec["/body/sim/head"].attrs["static"]["Ellipsoids3D:half_sizes"][0],
                               45.0 * np.array([simulation.head.a1, simulation.head.a2, simulation.head.a3]), rtol=1e-6)
    # psi(t) about the exact precession axis, averaged over whole beats = the exact psi
    exact = dimensional.meta["simulation"]["exact_track_units"]
    for j in (1, 2, 3):
        psi = np.concatenate(rec[f"/plots/psi/sim/psi{j}"]["Scalars:scalars"].to_list())
        assert len(psi) == 2 * SAMPLES_PER_BEAT + 1
        mean = psi[:-1].mean()  # 2 whole beats, endpoint excluded: the rectangle rule is spectrally accurate
        assert mean == pytest.approx(exact[f"psi{j}_deg"], abs=1e-3)
    axis = rec["/sphere/sim/precession_axis"].attrs["static"]["Arrows3D:vectors"][0]
    np.testing.assert_allclose(axis / np.linalg.norm(axis), exact["precession_axis"], atol=1e-6)


def test_dimensionless_default_recording(tmp_path, simulation):
    report = log_simulation(simulation, tmp_path / "d.rrd", beats=1, samples_per_beat=20)
    assert report.n_samples.iloc[0] == 21  # 0..1 beat inclusive
    rec = read_rrd(tmp_path / "d.rrd")
    assert "beats" in rec["/world/sim/flagellum"].columns


def test_movie_of_a_simulation(tmp_path, simulation, dimensional):
    out = movie_from_simulation(simulation, tmp_path / "sim.mp4", dimensional, every=2, size=(480, 240))
    cap = cv2.VideoCapture(str(tmp_path / "sim.mp4"))
    expected = len(range(0, len(dimensional.data), 2))
    assert out["frames"] == expected == int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    assert (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (480, 240)
