"""The head axis from a centreline (body_frames axis_fit) and psi of imported SpermQ-MF exports,
against the simulation's head frame."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spermtrack.beat import body_frames
from spermtrack.beat.frame import centreline_array, phase_regression

from _spermq_sim import swimmer_centreline

FPS = 500.0
XYZ = dict(alpha=0.3)                                  # rolling human cell, xyz-model
KAPPA = dict(model="kappa", kappa0=0.2, tau=0.5)       # kappa-model (clamped at the junction)


def _axis_errors(ov, duration_s=0.2, noise=(0.0, 0.0), axis_fit="auto", seed=0):
    """Per-frame angle [deg] between the estimated and the simulated head axis, and body_frames' output."""
    truth = swimmer_centreline("human", duration_s=duration_s, **ov)
    _, arc, c = centreline_array(truth.centreline, "human")
    if any(noise):
        c = c + np.random.default_rng(seed).normal(0.0, 1.0, c.shape) * np.array([noise[0], noise[0], noise[1]])
    fr = body_frames(arc, c, axis_fit=axis_fit)
    R = Rotation.from_quat(truth.head[["qw", "qx", "qy", "qz"]].to_numpy(), scalar_first=True)
    e3 = R.apply([0.0, 0.0, 1.0])
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", fr["e3"], e3), -1, 1))), fr


def test_the_proximal_slope_swings_with_the_beat_the_tilt_axis_does_not():
    slope, _ = _axis_errors(XYZ, axis_fit="slope")
    tilt, fr = _axis_errors(XYZ, axis_fit="auto")
    assert fr["axis_fit"] == "tilt" and fr["envelope_ratio"] > 1.5      # a linearly growing wave
    assert slope.mean() > 5.0                        # measured 8.5 deg mean, 12 deg max
    assert tilt.max() < 0.2                          # measured 0.03 deg


def test_a_clamped_flagellum_gets_the_junction_tangent_axis():
    slope, _ = _axis_errors(KAPPA, axis_fit="slope")
    auto, fr = _axis_errors(KAPPA, axis_fit="auto")
    tilt, _ = _axis_errors(KAPPA, axis_fit="tilt")
    assert fr["axis_fit"] == "clamped" and fr["envelope_ratio"] < 0.7   # a constant-amplitude wave
    assert auto.mean() < 1.0 < 2.5 < tilt.mean() and auto.mean() < slope.mean() / 3   # 0.8, 3.3, 3.3 deg


def test_per_frame_noise_of_the_proximal_slope_cancels():
    """The axis is moved by the rigid tilt of a fit over the whole flagellum: twice the default
    localisation noise (0.2 um in x, y and 0.5 um in z) leaves about 1.5 deg rms per frame, the
    proximal slope alone has 3.7 deg of noise on top of its 9 deg swing."""
    err, _ = _axis_errors(XYZ, duration_s=0.5, noise=(0.2, 0.5))
    assert np.sqrt(np.mean(err**2)) < 2.2 and err.max() < 6.0


def test_a_faulty_frame_does_not_move_the_others():
    truth = swimmer_centreline("human", duration_s=0.2, **XYZ)
    _, arc, c = centreline_array(truth.centreline, "human")
    clean = body_frames(arc, c)["e3"]
    bad = c.copy()
    bad[40, :-30] = bad[40, 30:]                     # frame 40 starts 16 um down the flagellum
    bad[40, -30:] = np.nan
    e3 = body_frames(arc, bad)["e3"]
    others = np.delete(np.arange(len(c)), 40)
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", e3[others], clean[others]), -1, 1))).max() < 0.1


def test_phase_regression_leaves_outliers_out():
    ph = np.linspace(0, 20 * np.pi, 400)
    y = 0.3 + 0.1 * np.cos(ph) - 0.05j * np.sin(2 * ph)
    y_bad = y.copy()
    y_bad[::37] += 5.0
    fit = phase_regression(y_bad, ph)
    assert np.abs(fit - y).max() < 1e-9
    assert np.abs(phase_regression(y_bad, ph, constant=True) - 0.3).max() < 1e-9     # the mean over the phase


def test_axis_fit_is_checked():
    _, arc, c = centreline_array(swimmer_centreline("human", duration_s=0.05).centreline, "human")
    with pytest.raises(ValueError, match="axis_fit must be one of"):
        body_frames(arc, c, axis_fit="wave")


def _imported_psi(tmp_path, ov, noise_factor=1.0, axis_fit="auto"):
    """psi of an exported, imported and conditioned simulated cell, and the truth."""
    from spermtrack.io import read_tracks
    from spermtrack.io.synthetic_spermq import ExportFaults
    from spermtrack.observables import estimate

    from _spermq_sim import swimmer_export

    faults = ExportFaults(z_noise_head_um=0.56 * noise_factor, z_noise_far_um=0.25 * noise_factor,
                          xy_noise_um=0.1 * noise_factor)
    _, truth = swimmer_export(tmp_path, "human", faults=faults, duration_s=1.0, **ov)
    tracks = read_tracks(tmp_path / "human_coordX.txt", fps=FPS, conditioning=True, axis_fit=axis_fit)
    est = estimate(tracks, n_boot=0).iloc[0]
    return est, truth.meta["simulation"]["exact_track_units"], tracks


def test_psi_of_an_imported_conditioned_export_within_2_degrees(tmp_path):
    est, ex, tracks = _imported_psi(tmp_path, XYZ)
    assert est.status == "ok" and tracks.meta["spermq"]["axis_fit"] == "tilt"
    for i in (1, 2, 3):                               # measured within 0.1 deg
        assert abs(est[f"psi{i}_deg"] - ex[f"psi{i}_deg"]) < 2.0, i


def test_the_old_slope_axis_overestimates_psi3(tmp_path):
    est, ex, _ = _imported_psi(tmp_path, XYZ, axis_fit="slope")
    assert est.psi3_deg > ex["psi3_deg"] + 5.0        # measured 15.8 vs 5.9 deg


# every cell whose beat the import measures with status ok (the rest: docs/flagellar-beat.md)
SLOW_CELLS = [("a0.1", dict(alpha=0.1), 1), ("a0.1", dict(alpha=0.1), 2), ("a0.3", XYZ, 2), ("kpi", dict(k=np.pi, alpha=0.3), 1),
              ("a0.5", dict(alpha=0.5), 1), ("a0.5", dict(alpha=0.5), 2), ("a0.8", dict(alpha=0.8), 1),
              ("kappa", KAPPA, 1)]


@pytest.mark.slow
@pytest.mark.parametrize("name,ov,noise", SLOW_CELLS, ids=[f"{n}-x{k}" for n, _, k in SLOW_CELLS])
def test_psi_of_imported_exports_of_rolling_cells(tmp_path, name, ov, noise):
    est, ex, tracks = _imported_psi(tmp_path, ov, noise)
    assert tracks.meta["spermq"]["beat_status"] == "ok"
    for i in (1, 2, 3):                               # measured within 1.1 deg
        assert abs(est[f"psi{i}_deg"] - ex[f"psi{i}_deg"]) < 2.0, i
