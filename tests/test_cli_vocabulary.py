"""One vocabulary: every track-reading command takes the shared options; help keeps its brackets."""
from __future__ import annotations

import json
import re

import pytest
from typer.main import get_command

from _cli_helpers import example_copy, invoke
from spermtrack.cli import app

TRACK_COMMANDS = ["validate", "convert", "analyze", "classify", "casa", "infer-asymmetry", "view", "beat"]
SHARED = {
    "import": ["--input-format", "-i", "--map", "--fps", "--units", "--time-units", "--pixel-size-um",
               "--head-axis-forward", "--axis-fit"],
    "conditioning": ["--condition", "--no-condition", "--jump-threshold", "--max-gap-frames", "--smooth-hz",
                     "--smooth-beats", "--trace-start-tolerance-um"],
    "species": ["--species", "--beat-band"],
    "beat frequency": ["--beat-frequency"],
    "parallelism": ["--jobs", "-j"],
}
OUTPUT = ["-o", "--output"]


def _options(name: str) -> set[str]:
    cmd = get_command(app).commands[name]  # type: ignore[attr-defined]
    return {o for p in cmd.params for o in (*p.opts, *getattr(p, "secondary_opts", []))}


@pytest.mark.parametrize("name", TRACK_COMMANDS)
def test_track_commands_take_the_shared_options(name):
    opts = _options(name)
    for group, names in SHARED.items():
        missing = [n for n in names if n not in opts]
        assert not missing, f"{name} lacks the {group} options {missing}"
    assert set(OUTPUT) <= opts
    cmd = get_command(app).commands[name]  # type: ignore[attr-defined]
    files = [p for p in cmd.params if p.name == "files"][0]
    assert files.nargs == -1  # several files, directories or globs


def test_the_shared_options_are_parsed_alike(tmp_path):
    """The same option line is accepted by every command that reads tracks (exit 0/1, not 2)."""
    path = example_copy(tmp_path, n_tracks=1, seconds=3)
    common = ["--fps", "50", "--beat-frequency", "10", "--species", "human", "--max-gap-frames", "3", "-j", "1"]
    for name in ["validate", "analyze", "classify", "casa", "infer-asymmetry"]:
        extra = ["--n-boot", "2"] if name in ("analyze", "infer-asymmetry") else []
        res = invoke(name, path, *common, *extra, "--format", "json")
        assert res.exit_code in (0, 1), (name, res.output)
    res = invoke("convert", path, *common, "-o", tmp_path / "c.csv")
    assert res.exit_code in (0, 1), res.output


def test_deprecated_aliases_are_hidden_but_work(tmp_path):
    path = example_copy(tmp_path, n_tracks=1, seconds=3)
    res = invoke("validate", path, "--json")
    assert res.exit_code == 0 and json.loads(res.stdout) == []
    assert "--json" not in invoke("validate", "--help").stdout
    assert "--beat-hz" not in invoke("infer-asymmetry", "--help").stdout
    assert "--workers" not in invoke("build-lut", "--help").stdout
    res = invoke("casa", path, "--beat-frequency", "10", "--beat-hz", "12")
    assert res.exit_code == 2 and "disagree" in res.stderr


def test_version_and_one_line_summaries():
    from spermtrack._version import __version__

    res = invoke("--version")
    assert res.exit_code == 0 and res.stdout.strip() == f"spermtrack {__version__}"
    cmds = get_command(app).commands  # type: ignore[attr-defined]
    for name, cmd in cmds.items():
        summary = (cmd.help or "").strip().splitlines()[0]
        assert summary and len(summary) <= 60, name  # fits the command list at 80 columns


@pytest.mark.parametrize("columns", ["80", "100"])
def test_help_keeps_brackets(columns):
    cmds = get_command(app).commands  # type: ignore[attr-defined]
    for name in cmds:
        res = invoke(name, "--help", env={"COLUMNS": columns})
        assert res.exit_code == 0, name
        text = res.stdout
        assert text.count("[") == text.count("]"), name
        # every unit the source help names is still printed
        cmd = cmds[name]
        wanted = set(re.findall(r"\[(um|s|deg|Hz|um/s|1/s)\]", " ".join(str(p.help or "") for p in cmd.params
                                                                         if not getattr(p, "hidden", False))))
        for unit in wanted:
            assert f"[{unit}]" in text, (name, unit)
    assert "[um]" in invoke("analyze", "--help", env={"COLUMNS": columns}).stdout
    assert "[Hz]" in invoke("casa", "--help", env={"COLUMNS": columns}).stdout


def test_o_is_always_the_result_table(tmp_path):
    """simulate: -o the summary, --tracks-out the track table; view: --rrd the recording, -o the report."""
    summary, tracks = tmp_path / "summary.json", tmp_path / "sim.csv"
    res = invoke("simulate", "--B", "0.1", "--beats", "3", "--samples-per-beat", "20", "-o", summary,
                 "--tracks-out", tracks)
    assert res.exit_code == 0, res.output
    row = json.loads(summary.read_text())[0]
    assert row["track_id"] == "sim" and "psi1_deg" in row
    assert json.loads((tmp_path / "summary.json.meta.json").read_text())["units"]["psi1_deg"] == "deg"
    assert (tmp_path / "sim.csv.meta.json").exists()
    path = example_copy(tmp_path, n_tracks=1, seconds=2)
    rrd, report = tmp_path / "rec.rrd", tmp_path / "report.csv"
    res = invoke("view", path, "--rrd", rrd, "-o", report, "--no-observables", "--no-modes")
    assert res.exit_code == 0, res.output
    assert rrd.stat().st_size > 0 and "viz_status_code" in report.read_text().splitlines()[0]
    old = tmp_path / "old.rrd"  # the old spelling still writes the recording, and says so
    res = invoke("view", path, "-o", old, "--no-observables", "--no-modes", "--no-casa")
    assert res.exit_code == 0 and old.exists() and "now --rrd" in res.stderr


def test_bare_command_prints_the_help_and_exits_2():
    res = invoke()
    assert res.exit_code == 2 and res.stderr.startswith("Usage:") and "error:" not in res.stderr
    assert "infer-asymmetry" in res.stderr
