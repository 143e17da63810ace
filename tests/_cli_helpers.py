"""Shared fixtures of the command-line tests: small copies of the bundled example tracks."""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pandas as pd
from typer.testing import CliRunner

from spermtrack.cli import app

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "example_tracks.csv"
runner = CliRunner()


def invoke(*args: str, env: dict | None = None):
    """Run ``spermtrack ARGS`` in process; stdout and stderr kept apart."""
    return runner.invoke(app, [str(a) for a in args], env=env)


def example_copy(folder: Path, name: str = "tracks.csv", n_tracks: int | None = None, ids: list[str] | None = None,
                 seconds: float | None = None) -> Path:
    """The example tracks (or the first ``n_tracks``, renamed to ``ids``, cut to ``seconds``) with their sidecar."""
    df = pd.read_csv(EXAMPLE, dtype={"track_id": str})
    keep = list(pd.unique(df["track_id"]))[: n_tracks or None]
    df = df[df["track_id"].isin(keep)]
    if seconds is not None:
        df = df[df["t"] <= seconds]
    if ids is not None:
        df = df.assign(track_id=df["track_id"].map(dict(zip(keep, ids))))
    path = folder / name
    df.to_csv(path, index=False, float_format="%.17g")
    meta = json.loads(Path(str(EXAMPLE) + ".meta.json").read_text())
    meta.pop("simulation", None)  # per-track truth of the original ids
    Path(str(path) + ".meta.json").write_text(json.dumps(meta))
    return path


def digest(*paths: Path) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()


def copy_example(folder: Path) -> Path:
    """The example file byte for byte (with its sidecar)."""
    out = folder / EXAMPLE.name
    shutil.copy(EXAMPLE, out)
    shutil.copy(str(EXAMPLE) + ".meta.json", str(out) + ".meta.json")
    return out
