"""Flagellar beat and roll from simulated SpermQ-MF exports (exact truth from the simulator)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spermtrack.beat import band_peak, beat_analysis, kymographs, per_beat
from spermtrack.io import read_tracks

from _beat_helpers import sim_centreline, simulation
from _io_helpers import write_spermq

FPS = 500.0
R0 = Rotation.from_euler("xyz", [0.3, 1.0, -0.5])

# rolling cells (roll up to 330 deg/beat) and a circling cell (planar asymmetric beat, no roll)
CELLS = [("xyz", dict(k=2 * np.pi, alpha=0.3, B=0.1)), ("xyz", dict(k=3 * np.pi, alpha=0.5)),
         ("xyz", dict(k=2 * np.pi, alpha=0.8)), ("xyz", dict(k=2 * np.pi, alpha=0.0, B=0.2)),
         ("kappa", dict(kappa0=0.3, tau=0.5))]


def _export(tmp_path, model, params, beat_hz=19.0, faults=True, gaps=True, **kw):
    """Export with faults: 0.1 um noise everywhere, 0.5 um z noise within 2.5 um of the head, empty frames."""
    frames, arc, lab, truth = sim_centreline(simulation(model, **params), beat_hz=beat_hz, fps=FPS, R0=R0,
                                             noise_um=0.1 if faults else 0.0, **kw)
    empty = []
    if faults:
        rng = np.random.default_rng(1)
        near = arc < 2.5
        lab[:, near, 2] += rng.normal(0, 0.5, (len(frames), int(near.sum())))
        for f in (17, 18, 101, 177) if gaps else ():
            empty += [(f, j) for j in range(len(arc))]
    path = write_spermq(tmp_path, "cell", frames, arc, lab, empty=empty)
    return read_tracks(path, fps=FPS), truth


@pytest.mark.parametrize("model,params", CELLS, ids=[f"{m}-{'-'.join(f'{k}{v:.2g}' for k, v in p.items())}"
                                                     for m, p in CELLS])
def test_beat_within_2_percent_and_roll_within_5_percent(tmp_path, model, params):
    tracks, truth = _export(tmp_path, model, params)
    row = beat_analysis(tracks).iloc[0]
    assert row.beat_status == "ok"
    assert abs(row.beat_frequency_hz - 19.0) < 0.02 * 19.0
    roll = truth["roll_hz"]
    assert abs(row.roll_hz - roll) < max(0.05 * abs(roll), 0.05)   # 0.05 Hz floor for the non-rolling cell
    # the sidecar carries the confident beat, so `analyze` gets it
    assert abs(tracks.meta["beat_frequency_hz"] - 19.0) < 0.02 * 19.0


def test_lab_frame_line_is_beat_minus_roll(tmp_path):
    """What a lab-frame spectrum reports for a rolling cell: |f - |f_roll||, not the beat."""
    tracks, truth = _export(tmp_path, "xyz", dict(k=2 * np.pi, alpha=0.3, B=0.1), faults=False)
    row = beat_analysis(tracks).iloc[0]
    assert abs(row.lab_peak_hz - (19.0 - abs(truth["roll_hz"]))) < 0.5
    assert abs(row.beat_frequency_hz - 19.0) < 0.1


def test_beat_outside_the_band_is_never_a_silent_answer(tmp_path):
    tracks, _ = _export(tmp_path, "xyz", dict(k=2 * np.pi, alpha=0.3, B=0.1))
    row = beat_analysis(tracks, band_hz=(25.0, 60.0)).iloc[0]
    assert row.beat_status in ("outside_band", "band_edge") and "19" in row.beat_note
    path = tmp_path / "cell_coordX.txt"
    tr = read_tracks(path, fps=FPS, band_hz=(25.0, 60.0))
    assert "beat_frequency_hz" not in tr.meta or tr.meta["beat_frequency_hz"] is None
    assert tr.meta["spermq"]["beat_status"] != "ok"
    assert any(p.kind == "beat_frequency" for p in tr.problems)
    # the band edge itself: the true line just inside the edge bin
    assert beat_analysis(tracks, band_hz=(18.5, 40.0)).iloc[0].beat_status == "band_edge"


def test_band_peak_statuses_on_signals():
    t = np.arange(500) / FPS
    one = np.sin(2 * np.pi * 20 * t)[:, None]
    assert band_peak(one, FPS, (5, 60))["status"] == "ok"
    two = one + 0.9 * np.sin(2 * np.pi * 33 * t)[:, None]
    r = band_peak(two, FPS, (5, 60))
    assert r["status"] == "ambiguous" and abs(r["second_hz"] - 33) < 1
    assert band_peak(np.zeros((500, 2)), FPS, (5, 60))["status"] == "no_signal"
    assert band_peak(one[:20], FPS, (5, 60))["status"] == "too_short"


def test_psi_of_the_imported_track_against_the_simulation(tmp_path):
    from spermtrack.observables import estimate

    # no empty frames here: filling gaps is the conditioning step's job; the estimator needs uniform sampling
    tracks, truth = _export(tmp_path, "xyz", dict(k=2 * np.pi, alpha=0.3, B=0.1), duration_s=1.0, gaps=False)
    est = estimate(tracks, n_boot=0).iloc[0]
    ex = truth["exact"]
    assert abs(est.psi1_deg - ex["psi1_deg"]) < 2.0 and abs(est.psi2_deg - ex["psi2_deg"]) < 2.0
    # the head axis from the flagellum's rigid tilt (axis_fit="auto"); the proximal slope gave
    # 14 vs 6 deg for this beat
    assert abs(est.psi3_deg - ex["psi3_deg"]) < 2.0


def test_per_beat_rows_follow_the_cell(tmp_path):
    tracks, truth = _export(tmp_path, "xyz", dict(k=2 * np.pi, alpha=0.3, B=0.1))
    pb = per_beat(tracks)
    assert len(pb) == 7                   # 0.5 s at 19 Hz = 9.5 beats, less those within a beat of the ends
    assert (abs(pb["beat_frequency_hz"] - 19.0) < 0.05 * 19).all()
    assert (abs(pb["roll_hz"] - truth["roll_hz"]) < 0.1 * abs(truth["roll_hz"])).all()
    assert (abs(pb["out_of_plane_ratio"] - 0.3) < 0.08).all()
    assert (abs(pb["amplitude_slope"] - 0.2) < 0.03).all()


def test_kymograph_curvature_of_the_kappa_model(tmp_path):
    """In-plane curvature of a planar kappa-model beat: kappa0 + A cos(k s - t) in 1/L."""
    tracks, truth = _export(tmp_path, "kappa", dict(kappa0=0.4, tau=0.0), faults=False)
    ky = kymographs(tracks)
    a3 = truth["a3_um"]
    sel = ky[(ky.s > a3 + 5) & (ky.s < a3 + 40)]
    kL = sel["curvature_per_um"] * 45.0
    assert abs(kL.mean() - 0.4) < 0.05                   # static curvature, the side of +xi1
    assert abs((kL.max() - kL.min()) / 2 - 1.0) < 0.15   # amplitude A_kappa = 1


def test_xyz_fit_against_the_simulated_waveform(tmp_path):
    from spermtrack.beat.fit import fit_xyz

    tracks, _ = _export(tmp_path, "xyz", dict(k=2 * np.pi, alpha=0.3, B=0.1))
    row = fit_xyz(tracks).iloc[0]
    assert abs(row.A - 0.2) < 0.015 and row.A_lo <= row.A <= row.A_hi
    assert abs(row.alpha - 0.3) < 0.03
    assert abs(row.k - 2 * np.pi) < 0.15 * 2 * np.pi     # measured +10 %: the wave is cut at unit arclength
    assert row.residual_um < 0.3                          # 0.1 um noise + the model's rigid-axis mismatch


@pytest.mark.parametrize("faults", [False, True])
def test_kappa_fit_against_the_simulated_waveform(tmp_path, faults):
    from spermtrack.beat.fit import fit_kappa

    tracks, _ = _export(tmp_path, "kappa", dict(kappa0=0.2, tau=0.5), faults=faults)
    row = fit_kappa(tracks).iloc[0]
    tol = 0.05 if faults else 0.01
    assert abs(row.kappa0 - 0.2) < tol
    if faults:                                            # noise-free, the interval is ~1e-4 wide around a 1e-3 bias
        assert row.kappa0_lo < 0.2 < row.kappa0_hi
    assert abs(row.A_kappa - 1.0) < 5 * tol
    assert abs(row.k - 2 * np.pi) < 0.03 * 2 * np.pi
    assert abs(row.beat_frequency_hz - 19.0) < 0.02 * 19
    if not faults:                                        # torsion needs the third derivative: noise-free only
        assert abs(row.tau - 0.5) < 0.05


def test_head_axis_from_the_junction_tangent_option():
    """The parabola's tangent at the junction follows a clamped flagellum's head axis better than the slope."""
    from spermtrack.beat import body_frames

    frames, arc, lab, truth = sim_centreline(simulation("kappa", kappa0=0.3, tau=0.5), beat_hz=19.0, R0=R0)
    e3_true = truth["R"].as_matrix()[:, :, 2]
    err = {}
    for fit in ("slope", "tangent"):
        e3 = body_frames(arc, lab, axis_fit=fit)["e3"]
        err[fit] = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", e3, e3_true), -1, 1))).mean()
    assert err["tangent"] < 1.5 < 3.0 < err["slope"]


def test_immotile_cell_in_a_z_scan_has_no_beat(tmp_path):
    from spermtrack.io.synthetic_spermq import ExportFaults, write_synthetic_spermq

    from _spermq_sim import zscan_centreline

    write_synthetic_spermq(zscan_centreline(), tmp_path / "z", faults=ExportFaults(), seed=0, fps=FPS)
    tracks = read_tracks(tmp_path / "z_coordX.txt", fps=FPS)
    row = beat_analysis(tracks).iloc[0]
    assert row.beat_status == "no_beat" and "immotile" in row.beat_note
    assert tracks.meta.get("beat_frequency_hz") is None       # nothing confident goes into the sidecar


@pytest.mark.parametrize("cell", ["human", "urchin"])
@pytest.mark.parametrize("conditioning", [None, True])
def test_realistic_faulty_exports(tmp_path, cell, conditioning):
    """All the faults of real exports (empty, partial, jump and late-start frames, z noise near the head)."""
    from spermtrack.io.synthetic_spermq import ExportFaults

    from _spermq_sim import swimmer_export

    export, truth = swimmer_export(tmp_path, cell, faults=ExportFaults(), duration_s=1.0)
    tracks = read_tracks(tmp_path / f"{cell}_coordX.txt", fps=FPS, conditioning=conditioning)
    row = beat_analysis(tracks).iloc[0]
    f = truth.meta["beat_frequency_hz"]
    roll = truth.meta["simulation"]["exact_track_units"]["roll_per_beat_deg"] / 360 * f
    assert row.beat_status == "ok" and abs(row.beat_frequency_hz - f) < 0.02 * f
    assert abs(row.roll_hz - roll) < max(0.05 * abs(roll), 0.05)


@pytest.mark.parametrize("case", ["three_frames", "two_arcs", "head_only", "static"])
def test_degenerate_centrelines_give_a_status_not_an_error(tmp_path, case):
    from spermtrack.beat import fit_kappa, fit_xyz

    from _io_helpers import spermq_truth

    frames, arc, lab, _, _ = spermq_truth(n_frames=60)
    if case == "three_frames":
        frames, lab = frames[:3], lab[:3]
    elif case == "two_arcs":
        arc, lab = arc[:2], lab[:, :2]
    elif case == "head_only":
        lab[:, 1:] = np.nan
    else:  # a straight flagellum that never moves
        lab[:] = lab[:1, :1] + arc[None, :, None] * np.array([0.0, 0.0, 1.0])
    tracks = read_tracks(write_spermq(tmp_path, case, frames, arc, lab), fps=FPS)
    rows = beat_analysis(tracks)
    assert len(rows) == 1 and rows.beat_status.iloc[0] in ("no_signal", "too_short", "no_beat")
    assert tracks.meta.get("beat_frequency_hz") is None
    per_beat(tracks), kymographs(tracks), fit_xyz(tracks), fit_kappa(tracks)   # none raises
