"""Terminal output of the main commands at 100 columns, on the bundled example tracks.

The expected text is in ``tests/snapshots/``; after an intended change of a table, regenerate it
with ``SPERMTRACK_UPDATE_SNAPSHOTS=1 pytest tests/test_cli_snapshots.py`` and review the diff.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from _cli_helpers import invoke

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOTS = Path(__file__).resolve().parent / "snapshots"
EX = "examples/example_tracks.csv"

CASES = {
    "analyze": ["analyze", EX, "--n-boot", "0", "-j", "1"],
    "casa": ["casa", EX],
    "classify": ["classify", EX, "-j", "1"],
    "infer_asymmetry": ["infer-asymmetry", EX, "--n-boot", "50"],
    "validate": ["validate", "examples/trackmate_spots.csv", "--fps", "10"],
    "simulate": ["simulate", "--B", "0.2", "--beats", "2", "--samples-per-beat", "20"],
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_terminal_output_at_100_columns(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    res = invoke(*CASES[name], env={"COLUMNS": "100"})
    assert res.exit_code in (0, 1), res.output
    text = res.stdout
    assert max(len(line) for line in text.splitlines()) <= 100
    snap = SNAPSHOTS / f"{name}.txt"
    if os.environ.get("SPERMTRACK_UPDATE_SNAPSHOTS"):
        snap.write_text(text, encoding="utf-8")
    assert snap.exists(), f"no snapshot {snap}: run with SPERMTRACK_UPDATE_SNAPSHOTS=1"
    assert text == snap.read_text(encoding="utf-8")
