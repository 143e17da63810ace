"""``python -m spermtrack.classify.train`` never overwrites the bundled table unless told to."""
from pathlib import Path

import pandas as pd
import pytest

from spermtrack.classify import train
from spermtrack.classify.model import training_table_path


@pytest.fixture
def tiny_library(monkeypatch):
    """Replace the 6-minute simulation library by a two-row table (the output path is what is tested)."""
    table = pd.DataFrame({"point": [0, 1], "label": ["SR", "CR"], "feature": [0.5, 1.5]})
    monkeypatch.setattr(train, "build_library", lambda *a, **k: table)
    monkeypatch.setattr(train, "compact", lambda t: t)

    class _Model:  # the fitted classifier is written next to the table; its fit is tested elsewhere
        def save(self, path, table_sha256):
            Path(path).write_text(table_sha256)

    monkeypatch.setattr(train, "fit_training_table", lambda path: _Model())
    return table


def test_default_output_is_the_current_folder(tiny_library, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    bundled = training_table_path()
    before = bundled.stat().st_mtime_ns
    assert train.main(["--n-analytic", "0", "--n-random", "0"]) == 0
    written = tmp_path / bundled.name
    assert pd.read_csv(written, comment="#")["label"].tolist() == ["SR", "CR"]
    assert bundled.stat().st_mtime_ns == before
    assert (tmp_path / "mode_classifier.npz").exists()  # the model goes next to the table written


def test_explicit_output_and_replace_bundled_exclude_each_other(tmp_path):
    with pytest.raises(SystemExit) as exc:
        train.main(["--replace-bundled", "-o", str(tmp_path / "x.csv")])
    assert exc.value.code == 2


def test_explicit_output_path(tiny_library, tmp_path):
    out = tmp_path / "sub" / "lib.csv"
    assert train.main(["-o", str(out), "--n-analytic", "0", "--n-random", "0"]) == 0
    assert Path(out).read_text().startswith("# spermtrack path-mode training table")
