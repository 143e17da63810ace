import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_sessionstart(session):
    """With SPERMTRACK_TEST_INSTALLED=1 (as in .ci/run) the suite must test the installed wheel.

    Run it as ``python -P -m pytest`` (``-P``: the current folder is not put on ``sys.path``), so
    that ``import spermtrack`` finds the installed package and its data files, not the source tree.
    """
    if os.environ.get("SPERMTRACK_TEST_INSTALLED"):
        import sim
        import spermtrack

        for module in (spermtrack, sim):
            where = Path(module.__file__).resolve()
            if where.is_relative_to(ROOT / module.__name__):
                raise pytest.UsageError(f"{module.__name__} was imported from the source tree ({where}), "
                                        "not from the installed wheel: run `python -P -m pytest`")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
