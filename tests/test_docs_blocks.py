"""Every code block of README.md and docs/**/*.md runs, so the documentation cannot rot.

Convention for everyone who writes a page (announced here; the docs pages repeat it):

* A fenced block marked ```` ```bash ```` runs with ``bash -e -o pipefail`` in a fresh temporary
  folder, one folder per page, that holds a copy of the repository's ``examples/`` folder (what a
  clone of the repository gives a user). There ``spermtrack`` is the command of the package under
  test and ``python`` its interpreter (the installed wheel in ``.ci/run``).
* A block marked ```` ```python ```` runs in the same folder; the Python blocks of one page share
  one namespace, in page order, as in a notebook. Bash and Python blocks of a page run in the order
  they appear, so a block may use a file that an earlier block wrote.
* A block whose fence is preceded (blank lines allowed) by ``<!-- not-run: REASON -->`` is not run;
  the reason is required (e.g. ``<!-- not-run: needs a Dask cluster -->``).
* Blocks in any other language (``text``, ``console``, ``json``, none) are shown, never run.

Every block must run on inputs that ship with the package or the repository's ``examples/``, or
that an earlier block of the same page made (e.g. ``spermtrack simulate ... -o sim.csv``).
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: developer-only pages, not part of the site (mkdocs.yml ``exclude_docs``): their blocks are API sketches
DEVELOPER_PAGES = {ROOT / "docs" / "CONTRACTS.md"}
PAGES = sorted([ROOT / "README.md", *(p for p in (ROOT / "docs").rglob("*.md") if p not in DEVELOPER_PAGES)])
RUN_LANGUAGES = {"bash", "python"}
NOT_RUN = re.compile(r"^\s*<!--\s*not-run:\s*(?P<reason>.*?)\s*-->\s*$")
FENCE = re.compile(r"^(?P<indent>\s*)(?P<ticks>`{3,})(?P<lang>[\w+-]*)\s*$")
BLOCK_TIMEOUT_S = 300


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page: language, first line (1-based), source, skip reason."""

    page: Path
    line: int
    lang: str
    source: str
    skip: str | None

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks_of(page: Path) -> list[Block]:
    """Fenced blocks of a markdown page, with the ``not-run`` reason of each (None: run it)."""
    lines = page.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, ticks, lang = m["indent"], m["ticks"], m["lang"].lower()
        start = i
        body: list[str] = []
        i += 1
        while i < len(lines) and not re.match(rf"^\s*{ticks}\s*$", lines[i]):
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i].lstrip())
            i += 1
        if i == len(lines):
            raise ValueError(f"{page}:{start + 1}: code block never closed")
        i += 1
        j = start - 1
        while j >= 0 and not lines[j].strip():
            j -= 1
        skip = None
        if j >= 0 and (n := NOT_RUN.match(lines[j])):
            skip = n["reason"]
            if not skip:
                raise ValueError(f"{page}:{j + 1}: <!-- not-run: --> needs a reason")
        out.append(Block(page, start + 1, lang, "\n".join(body) + "\n", skip))
    return out


def _shims(folder: Path) -> Path:
    """``spermtrack``, ``python`` and ``python3`` commands bound to this interpreter."""
    bin_dir = folder / ".docs-bin"
    bin_dir.mkdir()
    for name, target in {"spermtrack": f'"{sys.executable}" -m spermtrack',
                         "python": f'"{sys.executable}"', "python3": f'"{sys.executable}"'}.items():
        shim = bin_dir / name
        shim.write_text(f'#!/bin/sh\nexec {target} "$@"\n')
        shim.chmod(shim.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return bin_dir


def _run_bash(block: Block, folder: Path, env: dict[str, str]) -> None:
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", block.source], cwd=folder, env=env,
                          capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S)
    if proc.returncode != 0:
        pytest.fail(f"{block.where}: bash block exited {proc.returncode}\n--- block ---\n{block.source}"
                    f"--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-4000:]}")


def _run_python(block: Block, namespace: dict[str, object]) -> None:
    code = compile(block.source, block.where, "exec")
    try:
        exec(code, namespace)
    except Exception as exc:  # report the page and line, keep the traceback
        raise AssertionError(f"{block.where}: python block raised {type(exc).__name__}: {exc}") from exc


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_code_blocks_of_page_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Run every bash and python block of one page, in order, in a fresh folder."""
    runnable = [b for b in blocks_of(page) if b.lang in RUN_LANGUAGES and b.skip is None]
    if not runnable:
        pytest.skip(f"{page.name}: no runnable code block")
    shutil.copytree(ROOT / "examples", tmp_path / "examples",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    env = dict(os.environ, MPLBACKEND="Agg", COLUMNS="100", NO_COLOR="1")
    env["PATH"] = f"{_shims(tmp_path)}{os.pathsep}{env.get('PATH', '')}"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, object] = {"__name__": "__docs__"}
    for block in runnable:
        if block.lang == "bash":
            _run_bash(block, tmp_path, env)
        else:
            _run_python(block, namespace)


def test_not_run_marker_is_parsed(tmp_path: Path) -> None:
    """The skip convention: a marker with a reason skips only the block right after it."""
    page = tmp_path / "p.md"
    page.write_text("text\n\n<!-- not-run: needs a cluster -->\n\n```bash\nexit 1\n```\n\n```python\nx = 1\n```\n"
                    "\n```text\nout\n```\n")
    blocks = blocks_of(page)
    assert [(b.lang, b.skip, b.line) for b in blocks] == [("bash", "needs a cluster", 5), ("python", None, 9),
                                                          ("text", None, 13)]
    page.write_text("<!-- not-run: -->\n```bash\nexit 1\n```\n")
    with pytest.raises(ValueError, match="needs a reason"):
        blocks_of(page)


def test_readme_is_short() -> None:
    """The README says what the package is, the two commands, a tour and links: under 10 KB."""
    assert (ROOT / "README.md").stat().st_size < 10_000


def test_no_page_or_module_cites_the_internal_specification() -> None:
    """Users do not have the project's internal specification: pages and code explain the method."""
    offenders = []
    for folder, pattern in (("spermtrack", "*.py"), ("sim", "*.py"), ("docs", "*.md"), ("data_schema", "*")):
        for f in (ROOT / folder).rglob(pattern):
            if f.is_file() and f.suffix in {".py", ".md", ".json"} and re.search(r"\bSPEC\b", f.read_text("utf-8")):
                offenders.append(str(f.relative_to(ROOT)))
    if re.search(r"\bSPEC\b", (ROOT / "README.md").read_text("utf-8")):
        offenders.append("README.md")
    assert offenders == []
