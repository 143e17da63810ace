"""``spermtrack classify FILE``: output contract and exit codes."""
import json

import pandas as pd
from typer.testing import CliRunner

from spermtrack import Tracks
from spermtrack.cli import app
from spermtrack.classify.synthetic import MODE_EXAMPLES, screw_track
from spermtrack.io import write_tracks


def _file(tmp_path, with_short=False):
    frames = [screw_track(**MODE_EXAMPLES["TR"], beats=30, track_id="tr"),
              screw_track(**MODE_EXAMPLES["HL"], beats=30, track_id="hl")]
    if with_short:
        frames.append(screw_track(**MODE_EXAMPLES["TR"], beats=2, track_id="short"))
    meta = {"fps": 100.0, "beat_frequency_hz": 10.0, "units": {"length": "um", "time": "s"}}
    return write_tracks(Tracks(pd.concat(frames, ignore_index=True), meta), tmp_path / "tracks.csv")


def test_classify_json_records_and_exit_codes(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["classify", str(_file(tmp_path)), "--format", "json"])
    assert res.exit_code == 0, res.output
    records = json.loads(res.stdout)
    assert [r["track_id"] for r in records] == ["hl", "tr"]
    assert {"mode", "mode_confidence", "mode_status", "mode_rule", "p_HL", "path_loop_rate"} <= set(records[0])
    assert {r["track_id"]: r["mode_rule"] for r in records} == {"hl": "HL", "tr": "TR"}


def test_classify_reports_unclassifiable_tracks_and_writes_files(tmp_path):
    out = tmp_path / "modes.parquet"
    res = CliRunner().invoke(app, ["classify", str(_file(tmp_path, with_short=True)), "-o", str(out)])
    assert res.exit_code == 1
    table = pd.read_parquet(out)
    assert len(table) == 3
    assert table.set_index("track_id").loc["short", "mode"] == "unclassified"


def test_classify_usage_errors(tmp_path):
    runner = CliRunner()
    assert runner.invoke(app, ["classify", str(tmp_path / "missing.csv")]).exit_code == 2
    assert runner.invoke(app, ["classify", str(_file(tmp_path)), "--beat-frequency", "-3"]).exit_code == 2
