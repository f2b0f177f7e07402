"""Every shell and Python example in README.md and docs/*.md runs (issue 17), so none can rot.

A fenced block's language says what it is:

* ``bash`` / ``sh``: an example, run with ``bash -e`` (``torus-mesh`` and ``python`` are this
  interpreter's);
* ``python``: an example, run as a script;
* ``bash setup``: the set-up commands of the README, not run here: ``.ci/run`` runs command 2
  itself, and this test checks that it is the README's;
* ``text``: output, a listing or anything else that is not run.

The blocks of one file run in order in one scratch folder, so a later block can use the files
an earlier one wrote (a cloud, then its mesh). A block without a language fails the test.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.M | re.S)
RUNNERS = {"bash": "bash", "sh": "bash", "python": "python"}
NOT_RUN = {"text", "bash setup"}
TIMEOUT = 300  # seconds per block: the examples use small built-in data


def blocks(path: Path):
    """(line number, info string, code) of every fenced block in a Markdown file."""
    text = path.read_text()
    for m in FENCE.finditer(text):
        yield text.count("\n", 0, m.start()) + 1, m.group(1).strip(), m.group(2)


def _bin_dir(tmp: Path) -> Path:
    """``torus-mesh`` and ``python`` commands that run this interpreter on this source tree."""
    bin_dir = tmp / "_bin"
    bin_dir.mkdir()
    for name, command in (("torus-mesh", f'"{sys.executable}" -m torus_core.cli'),
                          ("python", f'"{sys.executable}"'), ("python3", f'"{sys.executable}"')):
        script = bin_dir / name
        script.write_text(f'#!/bin/sh\nexec {command} "$@"\n')
        script.chmod(0o755)
    return bin_dir


@pytest.mark.parametrize("doc", DOCS, ids=[p.relative_to(ROOT).as_posix() for p in DOCS])
def test_examples_run(doc, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg",
               PATH=f"{_bin_dir(tmp_path)}{os.pathsep}{os.environ.get('PATH', '')}",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    ran = 0
    for line, info, code in blocks(doc):
        where = f"{doc.relative_to(ROOT)}:{line}"
        assert info, f"{where}: a fenced block needs a language (bash, python or text)"
        if info in NOT_RUN:
            continue
        assert info in RUNNERS, f"{where}: unknown block language {info!r}; use one of " \
                                f"{', '.join(sorted(RUNNERS) + sorted(NOT_RUN))}"
        if RUNNERS[info] == "bash":
            cmd = ["bash", "-e", "-o", "pipefail", "-c", code]
        else:
            script = tmp_path / f"_example_{line}.py"
            script.write_text(code)
            cmd = [sys.executable, str(script)]
        r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=TIMEOUT)
        assert r.returncode == 0, (f"{where}: example failed (exit {r.returncode})\n"
                                   f"--- stdout\n{r.stdout[-2000:]}\n--- stderr\n"
                                   f"{r.stderr[-3000:]}")
        ran += 1
    if doc.name == "README.md":
        assert ran >= 4


def test_ci_runs_exactly_the_readme_test_command():
    setup = [code for _, info, code in blocks(ROOT / "README.md") if info == "bash setup"]
    assert len(setup) == 1
    commands = [ln.strip() for ln in setup[0].splitlines() if ln.strip() and
                not ln.lstrip().startswith("#")]
    assert commands == ["bash scripts/setup.sh && .venv/bin/torus-mesh demo --out demo_out",
                        "bash scripts/setup.sh --test && .venv/bin/python -m pytest"]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert commands[1] in [ln.strip() for ln in ci]


def test_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) < 250


def test_no_absolute_paths_of_a_developer_machine():
    try:
        files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                               check=True).stdout.decode().split("\0")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    # written in two parts so that this file does not match itself
    patterns = re.compile("|".join(["/" + "work/", "/" + "root/", "/" + "home/",
                                    "/" + "Users/", "this " + "machine"]))
    hits = []
    for name in filter(None, files):
        path = ROOT / name
        if not path.is_file() or path.suffix in (".png", ".npz", ".zip", ".whl", ".blend"):
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        hits += [f"{name}:{i}: {ln.strip()[:100]}" for i, ln in enumerate(text.splitlines(), 1)
                 if patterns.search(ln)]
    assert not hits, "machine-specific paths or phrases:\n" + "\n".join(hits)
