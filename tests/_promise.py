"""Helpers for the error-promise tests: run the CLI in-process and check what it left behind.

The promise (docs/errors.md): an error prints exactly one line ``torus-mesh: error: ...`` on
stderr, exits 2, creates or changes no file and never touches an input; a success writes valid
outputs; no temporary file remains either way.
"""
import contextlib
import hashlib
import io
import os
import warnings
from pathlib import Path

from torus_core.cli import main
from torus_core.io import TEMP_PREFIX

#: What a test leaves in an output path to prove a failed run did not touch it.
PREVIOUS = b"previous output, must survive\n"


def write_inputs(folder, n=400):
    """in.csv (a Clifford torus of n points), mesh.npz and mesh.ply of it in ``folder``.
    Returns (points, columns, mesh)."""
    from torus_core import mesh_torus
    from torus_core.io import write_mesh, write_points

    from _clouds import cloud

    p, _, c, _ = cloud("clifford", n)
    write_points(Path(folder) / "in.csv", p, c)
    mesh = mesh_torus(p, columns=c)
    write_mesh(Path(folder) / "mesh.npz", mesh)
    write_mesh(Path(folder) / "mesh.ply", mesh)
    return p, c, mesh


class Run:
    def __init__(self, rc, out, err):
        self.rc, self.out, self.err = rc, out, err

    @property
    def err_lines(self):
        return [ln for ln in self.err.splitlines() if ln.strip()]

    def __repr__(self):
        return f"Run(rc={self.rc}, err={self.err!r}, out={self.out[:200]!r})"


def _entry_point_installed() -> bool:
    """Whether export-meshlab reaches ``torus-mesh`` (the package is installed, not only on
    PYTHONPATH)."""
    from importlib.metadata import entry_points

    return any(ep.name == "export-meshlab" for ep in entry_points(group="torus_mesh.commands"))


def run_cli(argv) -> Run:
    """``torus-mesh ARGV`` in this process: (exit status, stdout, stderr)."""
    argv = [str(a) for a in argv]
    run = main
    if argv[:1] == ["export-meshlab"] and not _entry_point_installed():
        from plugin_meshlab.__main__ import main as run  # same command, same runner
    out, err = io.StringIO(), io.StringIO()
    # warnings count as stderr lines, as a user would see them (pytest would swallow them)
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.resetwarnings()  # Python's default filters: what a user of the CLI sees
        warnings.simplefilter("default")
        for hidden in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                       ResourceWarning):
            warnings.simplefilter("ignore", hidden)  # inserted in front: these win
        try:
            rc = run(argv)
        except SystemExit as e:  # --help / --version
            rc = e.code
    shown = "".join(f"{w.category.__name__}: {w.message}\n" for w in caught)
    return Run(rc, out.getvalue(), err.getvalue() + shown)


def snapshot(folder) -> dict:
    """Every file under ``folder`` (recursively, hidden ones too) -> (size, sha256, mtime_ns)."""
    state = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = Path(root) / name
            rel = str(p.relative_to(folder))
            if p.is_dir():
                state[rel + "/"] = "dir"
            else:
                with open(p, "rb") as fh:  # not Path.read_bytes: a test may patch that
                    data = fh.read()
                state[rel] = (len(data), hashlib.sha256(data).hexdigest(), p.stat().st_mtime_ns)
    return state


def temp_files(folder) -> list:
    return [str(p) for p in Path(folder).rglob(TEMP_PREFIX + "*")]


def assert_one_error_line(run: Run, match=None):
    """Exit 2, exactly one non-empty stderr line, in the one-line form, no traceback."""
    assert run.rc == 2, run
    assert len(run.err_lines) == 1, run
    line = run.err_lines[0]
    assert line.startswith("torus-mesh: error: "), run
    assert "Traceback" not in run.err and "internal error" not in line, run
    if match is not None:
        import re

        assert re.search(match, line), (match, line)


def assert_error_promise(run: Run, before: dict, folder, match=None):
    """The whole promise for a failed run: one line, exit 2, the folder exactly as before."""
    assert_one_error_line(run, match)
    after = snapshot(folder)
    assert after == before, {"created or changed": sorted(set(after.items()) ^ set(before.items()))}
