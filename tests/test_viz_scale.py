"""Recordings of many tracks: the population overview, the detailed sample and tracks left out."""
import numpy as np
import pandas as pd

from spermtrack import Tracks
from spermtrack.viz import log_tracks, read_rrd
from spermtrack.viz.rerun_log import sample_tracks

from _viz_helpers import spinning_top


def _population(n=30, frames=60):
    parts = [spinning_top(frames, 100.0, f"c{i:02d}", x0=(3.0 * i, 0.0, 0.0))[0] for i in range(n)]
    data = pd.concat(parts, ignore_index=True)
    data.loc[(data["track_id"] == "c07") & (data.groupby("track_id").cumcount() < 4), "x"] = np.nan
    return Tracks(data, {"fps": 100.0})


def test_population_overview_holds_every_track_and_a_sample_gets_detail(tmp_path):
    tracks = _population()
    modes = pd.DataFrame({"track_id": tracks.track_ids, "mode": ["HL"] * 15 + ["TR"] * 15})
    report = log_tracks(tracks, tmp_path / "p.rrd", modes=modes, detail_tracks=5)
    assert list(report["track_id"]) == tracks.track_ids  # every track reported, in order
    detailed = report[report["viz_status"].str.startswith("ok") & ~report["viz_status"].str.contains("overview")]
    assert len(detailed) == 5 and detailed["track_id"].tolist() == sample_tracks(tracks.track_ids, 5)[0]
    c07 = report.set_index("track_id").loc["c07"]
    assert c07["n_drawn"] == 56 and "4 rows with non-finite t or position not drawn" in c07["viz_status"]
    rec = read_rrd(tmp_path / "p.rrd")
    heads = rec["/world/population/heads"]
    assert sum(len(p) for p in heads["Points3D:positions"]) == 30 * 60 - 4
    # at t = 0.2 s every track's head is where its table says (rerun stores float32)
    at = heads.iloc[int(np.flatnonzero(np.isclose(heads["time"], 0.2))[0])]
    want = tracks.data[np.isclose(tracks.data["t"], 0.2)][["x", "y", "z"]].to_numpy()
    got = np.asarray(at["Points3D:positions"])
    np.testing.assert_allclose(got[np.lexsort(got.T[::-1])], want[np.lexsort(want.T[::-1])], rtol=2e-6, atol=2e-5)
    colours = set(np.asarray(at["Points3D:colors"]).ravel().tolist())  # packed RGBA
    assert len(colours) == 2  # one colour per path mode
    assert len(rec["/world/population/paths"].attrs["static"]["LineStrips3D:strips"]) == 30
    per_track = {k.split("/")[2] for k in rec if k.startswith("/world/c")}
    assert per_track == set(detailed["track_id"])


def test_max_tracks_leaves_tracks_out_with_a_note(tmp_path):
    tracks = _population(12, 30)
    report = log_tracks(tracks, tmp_path / "m.rrd", max_tracks=4)
    left = report[report["viz_status"].str.startswith("left out")]
    assert len(report) == 12 and len(left) == 8 and (left["n_drawn"] == 0).all()
    assert "draws 4 of 12 tracks" in left["viz_status"].iloc[0]
    drawn = sample_tracks(tracks.track_ids, 4)[0]
    assert drawn == ["c00", "c04", "c07", "c11"]
    rec = read_rrd(tmp_path / "m.rrd")
    assert {k.split("/")[2] for k in rec if k.startswith("/world/c")} == set(drawn)
    assert "/world/population/heads" not in rec  # 4 tracks: all in detail


def test_view_computes_each_table_only_for_the_tracks_that_show_it(tmp_path, monkeypatch):
    """``spermtrack view`` of many tracks: observables and CASA for the tracks drawn in detail, path
    modes for every drawn track (the overview's colours), and the same report as with every
    table computed for every track."""
    import importlib

    from spermtrack.io import write_tracks
    from spermtrack.viz.rerun_log import drawing_plan

    from _cli_helpers import invoke

    tracks = _population(n=12, frames=400)
    path = write_tracks(tracks, tmp_path / "pop.parquet")
    seen: dict[str, list] = {}
    for module, name in (("spermtrack.observables", "estimate"), ("spermtrack.casa", "casa"),
                         ("spermtrack.classify", "classify")):
        mod = importlib.import_module(module)
        original = getattr(mod, name)

        def recorded(tr, *args, _name=name, _original=original, **kwargs):
            seen[_name] = list(tr.track_ids)
            return _original(tr, *args, **kwargs)

        monkeypatch.setattr(mod, name, recorded)
    report = tmp_path / "report.csv"
    r = invoke("view", path, "--rrd", tmp_path / "v.rrd", "--max-tracks", "10", "--detail-tracks", "3",
               "-j", "1", "-o", report)
    assert r.exit_code in (0, 1), r.stderr
    drawn, detailed, left_out = drawing_plan(tracks.track_ids, 10, 3)
    assert len(drawn) == 10 and len(detailed) == 3 and len(left_out) == 2
    assert seen == {"estimate": detailed, "casa": detailed, "classify": drawn}
    # the recording's report: as from tables of every track
    monkeypatch.undo()
    from spermtrack.casa import casa
    from spermtrack.classify import classify
    from spermtrack.io import read_tracks
    from spermtrack.observables import estimate

    tracks = read_tracks(path)  # as the command reads it (the NaN rows of c07 reported and left out)
    full = log_tracks(tracks, tmp_path / "full.rrd", estimate(tracks), casa(tracks), modes=classify(tracks),
                      max_tracks=10, detail_tracks=3)
    got = pd.read_csv(report)
    pd.testing.assert_frame_equal(got[full.columns.tolist()].reset_index(drop=True), full, check_dtype=False)
