"""Fuzz the command line (``typer.testing.CliRunner`` on ``spermtrack.cli.app``) with hypothesis.

Random bytes, random tables, random sidecars and random track ids go through ``validate``,
``convert``, ``casa``, ``classify`` and ``analyze``. On every example:

* no traceback: the command ends with ``SystemExit`` (or returns), never another exception;
* the exit code is 0 (clean), 1 (input had problems) or 2 (unusable file or arguments);
* every valid track of the input (an id that is not blank with at least one row of finite
  ``t, x, y`` within the documented limits) is in the output (``convert``: the canonical
  table; the analyses: a row of the results table, whatever its status);
* the input files are unchanged on disk.

Bounded examples by default; ``-m slow`` runs the long profile.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from spermtrack.cli import app
from test_fuzz_importers import cells, ids, random_bytes, sidecars, valid_rows

# default run: few examples and no shrinking (a failure still shows its example), to stay within seconds
FAST = settings(max_examples=3, deadline=None, suppress_health_check=list(HealthCheck), database=None,
                phases=[Phase.explicit, Phase.reuse, Phase.generate])
LONG = settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck), database=None)

COMMANDS = {
    "validate": lambda f, o: ["validate", str(f), "--format", "csv"],
    "convert": lambda f, o: ["convert", str(f), "-o", str(o / "out.csv")],
    "casa": lambda f, o: ["casa", str(f), "--fps", "50", "-o", str(o / "out.csv")],
    "classify": lambda f, o: ["classify", str(f), "-o", str(o / "out.csv")],
    "analyze": lambda f, o: ["analyze", str(f), "--n-boot", "5", "-o", str(o / "out.csv")],
}


def digest(paths) -> list[str]:
    return [hashlib.sha256(p.read_bytes()).hexdigest() for p in paths]


def run(args: list[str]):
    res = CliRunner().invoke(app, args)
    exc = res.exception
    assert exc is None or isinstance(exc, SystemExit), f"{args[0]}: traceback {type(exc).__name__}: {exc}"
    assert res.exit_code in (0, 1, 2), (args, res.exit_code, res.output[-2000:])
    return res


def output_ids(out_dir: Path, command: str) -> set[str]:
    out = out_dir / "out.csv"
    if not out.exists():
        return set()
    df = pd.read_csv(out, dtype={"track_id": str}, keep_default_na=False)
    return set(df["track_id"]) if "track_id" in df.columns else set()


def check_file(tmp: Path, files: list[Path], command: str, expect_ids: set[str] | None = None) -> None:
    before = digest(files)
    out_dir = tmp / "out"
    out_dir.mkdir(exist_ok=True)
    res = run(COMMANDS[command](files[0], out_dir))
    assert digest(files) == before, "input changed on disk"
    if expect_ids and command != "validate" and res.exit_code != 2:
        missing = expect_ids - output_ids(out_dir, command)
        assert not missing, f"{command}: valid tracks missing from the output: {sorted(missing)}"


# ---------------------------------------------------------------- random bytes
@pytest.mark.parametrize("command", list(COMMANDS))
@FAST
@given(data=random_bytes, suffix=st.sampled_from([".csv", ".xml", ".mat", ".parquet", ".txt"]))
def test_cli_random_bytes(tmp_path_factory, command, data, suffix):
    tmp = tmp_path_factory.mktemp("cb")
    f = tmp / f"in{suffix}"
    f.write_bytes(data)
    check_file(tmp, [f], command)


@pytest.mark.slow
@pytest.mark.parametrize("command", list(COMMANDS))
@LONG
@given(data=random_bytes, suffix=st.sampled_from([".csv", ".xml", ".mat", ".parquet", ".txt"]))
def test_cli_random_bytes_long(tmp_path_factory, command, data, suffix):
    tmp = tmp_path_factory.mktemp("cb")
    f = tmp / f"in{suffix}"
    f.write_bytes(data)
    check_file(tmp, [f], command)


# ---------------------------------------------------------------- random tables (every valid track kept)
plain_ids = st.sampled_from(["a", "b", "c7", "NA", "null", "None", "nan", "1", "1.0", " a", "", "x y"])


@st.composite
def helix_tables(draw, id_strategy=plain_ids):
    """A few long helical tracks, with random bad cells dropped into them (text cells)."""
    names = draw(st.lists(id_strategy, min_size=1, max_size=3, unique=True))
    frames = []
    for k, name in enumerate(names):
        n = draw(st.integers(1, 60))
        t = np.arange(n) / 50.0
        frames.append(pd.DataFrame({"track_id": name, "t": t, "x": 5 * np.cos(6 * t) + 10 * k, "y": 5 * np.sin(6 * t),
                                    "z": 20 * t}))
    df = pd.concat(frames, ignore_index=True).astype({"t": object, "x": object, "y": object, "z": object})
    for c in ("t", "x", "y", "z"):
        df[c] = df[c].map(repr)
    for _ in range(draw(st.integers(0, 4))):
        i = draw(st.integers(0, len(df) - 1))
        df.loc[i, draw(st.sampled_from(["t", "x", "y", "z"]))] = draw(cells)
    return df


def check_table(tmp: Path, df: pd.DataFrame, command: str) -> None:
    f = tmp / "in.csv"
    df.to_csv(f, index=False)
    (tmp / "in.csv.meta.json").write_text(json.dumps({"fps": 50.0}))
    expect = set(valid_rows(df).index)
    check_file(tmp, [f, tmp / "in.csv.meta.json"], command, expect)


@pytest.mark.parametrize("command", ["convert", "casa", "classify", "analyze"])
@FAST
@given(df=helix_tables())
def test_cli_random_tables_keep_every_valid_track(tmp_path_factory, command, df):
    check_table(tmp_path_factory.mktemp("ct"), df, command)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["convert", "casa", "classify", "analyze"])
@LONG
@given(df=helix_tables())
def test_cli_random_tables_keep_every_valid_track_long(tmp_path_factory, command, df):
    check_table(tmp_path_factory.mktemp("ct"), df, command)


# ---------------------------------------------------------------- random ids (markup, control characters)
# every command prints ids literally (no markup, control characters escaped): a table, csv or messages
ID_COMMANDS = list(COMMANDS)


@pytest.mark.parametrize("command", ID_COMMANDS)
@FAST
@given(df=helix_tables(ids))
def test_cli_random_ids(tmp_path_factory, command, df):
    check_table(tmp_path_factory.mktemp("ci"), df, command)


@pytest.mark.slow
@pytest.mark.parametrize("command", ID_COMMANDS)
@LONG
@given(df=helix_tables(ids))
def test_cli_random_ids_long(tmp_path_factory, command, df):
    check_table(tmp_path_factory.mktemp("ci"), df, command)


# ---------------------------------------------------------------- random sidecars
def check_sidecar(tmp: Path, text: str, command: str) -> None:
    f = tmp / "in.csv"
    t = np.arange(40) / 50.0
    pd.DataFrame({"track_id": "a", "t": t, "x": np.cos(6 * t), "y": np.sin(6 * t), "z": t}).to_csv(f, index=False)
    side = tmp / "in.csv.meta.json"
    side.write_text(text)
    check_file(tmp, [f, side], command, {"a"})


@pytest.mark.parametrize("command", ["validate", "convert", "casa", "analyze"])
@FAST
@given(text=sidecars)
def test_cli_random_sidecars(tmp_path_factory, command, text):
    check_sidecar(tmp_path_factory.mktemp("cs"), text, command)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["validate", "convert", "casa", "analyze"])
@LONG
@given(text=sidecars)
def test_cli_random_sidecars_long(tmp_path_factory, command, text):
    check_sidecar(tmp_path_factory.mktemp("cs"), text, command)


# ---------------------------------------------------------------- random numeric options
@FAST
@given(fps=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -1.0, 1e300])))
@example(fps=1.3731309542599134e-204)  # found by hypothesis: every frame after the first beyond the limit
def test_cli_random_frame_rates(tmp_path_factory, fps):
    tmp = tmp_path_factory.mktemp("cf")
    f = tmp / "in.csv"
    pd.DataFrame({"cell": "a", "frame": range(20), "X": np.arange(20.0), "Y": 0.0}).to_csv(f, index=False)
    res = run(["convert", str(f), "--map", "track_id=cell,x=X,y=Y", "--fps", repr(fps), "-o", str(tmp / "o.csv")])
    if not (np.isfinite(fps) and fps > 0):
        expected = 2  # an unusable option
    elif 1 / fps * 19 <= 1e15:
        expected = 0
    else:  # frame 0 is at t = 0; the later frames' times pass the 1e15 limit: reported, left out
        expected = 1
    assert res.exit_code == expected, res.output
