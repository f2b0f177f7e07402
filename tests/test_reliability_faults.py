"""Faults (issue 12): read-only and full file systems, SIGINT / SIGTERM mid-run and mid-write,
Ctrl-C during start-up. After each: exit 2 (or 130 / 143) with one line, the previous output
intact, no temporary file left.

The file-system cases mount a small tmpfs and so need root (skipped with the reason otherwise);
the signal cases run the CLI in a subprocess (POSIX only).
"""
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from torus_core.io import write_points

from _clouds import cloud
from _promise import PREVIOUS, assert_error_promise, run_cli, snapshot, temp_files, write_inputs

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    write_inputs(d)
    big, _, cb, _ = cloud("clifford", 1500)  # a few seconds of work: time to interrupt it
    write_points(d / "big.csv", big, cb)
    return d


# --------------------------------------------------------------------------- file systems

def _can_mount():
    if not sys.platform.startswith("linux"):
        return "tmpfs mounts need Linux"
    if os.geteuid() != 0:
        return "mounting a tmpfs needs root (run the tests as root to include these cases)"
    return None


@pytest.fixture
def tmpfs(tmp_path):
    """mount(options) -> a folder on a fresh tmpfs; unmounted afterwards."""
    reason = _can_mount()
    if reason:
        print(f"skipped: {reason}")
        pytest.skip(reason)
    mounted = []

    def mount(options):
        d = tmp_path / f"fs{len(mounted)}"
        d.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            print(f"skipped: mount failed: {r.stderr.strip()}")
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
        mounted.append(d)
        return d

    yield mount
    for d in reversed(mounted):
        subprocess.run(["umount", str(d)], check=False)


def _commands(files, out_dir):
    """One command per output kind, each writing into ``out_dir``."""
    return {
        "mesh": ["mesh", files / "in.csv", "-o", out_dir / "out.ply", "--ascii", "--quiet"],
        "mesh-report": ["mesh", files / "in.csv", "-o", files / "never.npz", "--quiet",
                        "--report", out_dir / "out.ply"],
        "render": ["render", files / "mesh.npz", "-o", out_dir / "out.ply.png"],
        "view": ["view", files / "mesh.npz", "-o", out_dir / "out.html"],
        "export-meshlab": ["export-meshlab", files / "mesh.npz", "-o", out_dir / "out.ply"],
        "generate": ["generate", "synthetic", "--n", "3000", "-o", out_dir / "out.ply.csv"],
        "demo": ["demo", "--n", "500", "--quiet", "--out", out_dir],
    }


@pytest.mark.parametrize("command", ["mesh", "mesh-report", "render", "view", "export-meshlab",
                                     "generate", "demo"])
def test_read_only_file_system(files, tmpfs, command):
    d = tmpfs("size=1m")
    (d / "out.ply").write_bytes(PREVIOUS)
    subprocess.run(["mount", "-o", "remount,ro", str(d)], check=True)
    before = snapshot(d)
    run = run_cli(_commands(files, d)[command])
    assert_error_promise(run, before, d, match="(?i)read-only")
    assert (d / "out.ply").read_bytes() == PREVIOUS
    assert not (files / "never.npz").exists()


@pytest.mark.parametrize("command", ["mesh", "render", "view", "export-meshlab", "generate",
                                     "demo"])
def test_disk_full(files, tmpfs, command):
    if command == "render":
        pytest.importorskip("matplotlib")
    d = tmpfs("size=64k")
    (d / "out.ply").write_bytes(PREVIOUS)
    # leave a few kilobytes: every output here is larger
    try:
        with open(d / "filler", "wb") as fh:
            fh.write(b"\0" * (64 * 1024 - 8 * 1024))
    except OSError:
        pass
    before = snapshot(d)
    run = run_cli(_commands(files, d)[command])
    assert_error_promise(run, before, d, match="disk is full")
    assert (d / "out.ply").read_bytes() == PREVIOUS
    assert not temp_files(d)


# --------------------------------------------------------------------------- signals

# Runs the CLI as the torus-mesh executable does. SLOW_WRITE=name makes the write of that output
# stop after its first bytes (printing "writing NAME" on stderr) so a signal lands mid-write;
# SLOW_IMPORT=module stalls that import (printing "importing MODULE") for a start-up signal.
HARNESS = textwrap.dedent("""
    import os, sys, time
    slow_import = os.environ.get("SLOW_IMPORT")
    if slow_import:
        class Stall:
            def find_spec(self, name, path=None, target=None):
                if name == slow_import:
                    print("importing " + name, file=sys.stderr, flush=True)
                    time.sleep(60)
                return None
        sys.meta_path.insert(0, Stall())
    from torus_core.cli import console_main
    slow = os.environ.get("SLOW_WRITE")
    if slow:
        import torus_core.io as tio
        enter = tio.AtomicWriter.__enter__
        def slow_enter(self):
            fh = enter(self)
            if self.path.name != slow:
                return fh
            class Slow:
                def write(_, data):
                    fh.write(bytes(data)[:16]); fh.flush()
                    print("writing " + slow, file=sys.stderr, flush=True)
                    time.sleep(60)
                    return fh.write(bytes(data)[16:])
                def __getattr__(_, name):
                    return getattr(fh, name)
            return Slow()
        tio.AtomicWriter.__enter__ = slow_enter
    print("ready", file=sys.stderr, flush=True)
    console_main()  # what the torus-mesh executable runs
""")


def _start(argv, **env):
    if os.name != "posix":
        pytest.skip("POSIX signals")
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    environment = dict(os.environ, PYTHONPATH=path, **env)
    return subprocess.Popen(
        [sys.executable, "-c", HARNESS, *map(str, argv)], stderr=subprocess.PIPE,
        stdout=subprocess.PIPE, text=True, env=environment,
        # a shell may start background jobs with SIGINT ignored; the CLI sees the default
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _signal_when(proc, marker, signum, timeout=120):
    """Send ``signum`` once stderr shows a line starting with ``marker``; return (exit status,
    the stderr lines after that one)."""
    t0 = time.monotonic()
    for line in proc.stderr:
        if line.startswith(marker):
            proc.send_signal(signum)
            break
        assert time.monotonic() - t0 < timeout, "the marker never came"
    else:
        proc.wait()
        raise AssertionError(f"no {marker!r} line; exit {proc.returncode}")
    rest = proc.stderr.read()
    proc.wait(timeout=timeout)
    return proc.returncode, [ln for ln in rest.splitlines() if ln.strip()]


# stage lines that --progress prints when stderr is not a terminal
PROGRESS = re.compile(r"^torus-mesh: [a-z_]+ took \d+\.\d s$")


def _assert_one_signal_line(rc, lines, signum):
    assert rc == 128 + signum, (rc, lines)
    lines = [ln for ln in lines if not PROGRESS.match(ln)]
    assert len(lines) == 1, lines
    word = "interrupted" if signum == signal.SIGINT else "terminated"
    assert lines[0].startswith(f"torus-mesh: {word}"), lines
    assert "Traceback" not in lines[0]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_run(files, tmp_path, signum):
    (tmp_path / "out.ply").write_bytes(PREVIOUS)
    proc = _start(["mesh", files / "big.csv", "-o", tmp_path / "out.ply", "--progress",
                   "--report", tmp_path / "r.json"])
    rc, lines = _signal_when(proc, "torus-mesh: cycles", signum)
    _assert_one_signal_line(rc, lines, signum)
    assert (tmp_path / "out.ply").read_bytes() == PREVIOUS
    assert sorted(os.listdir(tmp_path)) == ["out.ply"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_write(files, tmp_path, signum):
    # the PLY is complete (waiting for the rename) while the report is being written: neither
    # may appear, the previous PLY stays
    (tmp_path / "out.ply").write_bytes(PREVIOUS)
    proc = _start(["mesh", files / "in.csv", "-o", tmp_path / "out.ply", "--quiet", "--report",
                   tmp_path / "r.json"], SLOW_WRITE="r.json")
    rc, lines = _signal_when(proc, "writing r.json", signum)
    _assert_one_signal_line(rc, lines, signum)
    assert (tmp_path / "out.ply").read_bytes() == PREVIOUS
    assert sorted(os.listdir(tmp_path)) == ["out.ply"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_on_the_fast_path_exits_at_once(tmp_path, signum):
    # above 5,000 points a worker thread meshes a subsample alongside: the process must not
    # wait for it (nor crash finalizing around it)
    p, _, c, _ = cloud("clifford", 6000)
    write_points(tmp_path / "in.csv", p, c)
    proc = _start(["mesh", tmp_path / "in.csv", "-o", tmp_path / "out.ply", "--progress"])
    rc, lines = _signal_when(proc, "torus-mesh: graph", signum, timeout=20)
    _assert_one_signal_line(rc, lines, signum)
    assert sorted(os.listdir(tmp_path)) == ["in.csv"]


def test_a_later_run_removes_what_sigkill_left(files, tmp_path):
    # SIGKILL cannot be caught: the killed run leaves its temporary file; the next run that
    # writes the same output removes it (its process is gone)
    (tmp_path / "out.ply").write_bytes(PREVIOUS)
    proc = _start(["mesh", files / "in.csv", "-o", tmp_path / "out.ply", "--quiet"],
                  SLOW_WRITE="out.ply")
    rc, _ = _signal_when(proc, "writing out.ply", signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert len(temp_files(tmp_path)) == 1 and (tmp_path / "out.ply").read_bytes() == PREVIOUS
    assert run_cli(["mesh", files / "in.csv", "-o", tmp_path / "out.ply", "--quiet"]).rc == 0
    assert sorted(os.listdir(tmp_path)) == ["out.ply"]
    assert (tmp_path / "out.ply").read_bytes() != PREVIOUS


def test_ctrl_c_during_start_up(tmp_path):
    proc = _start(["mesh", tmp_path / "in.csv", "-o", tmp_path / "out.ply"], SLOW_IMPORT="numpy")
    rc, lines = _signal_when(proc, "importing numpy", signal.SIGINT)
    _assert_one_signal_line(rc, lines, signal.SIGINT)
    assert os.listdir(tmp_path) == []


def test_export_meshlab_files_follow_the_umask(files, tmp_path):
    old = os.umask(0o027)
    try:
        assert run_cli(["export-meshlab", files / "mesh.npz", "-o", tmp_path / "e.ply"]).rc == 0
        assert run_cli(["view", files / "mesh.npz", "-o", tmp_path / "v.html"]).rc == 0
    finally:
        os.umask(old)
    modes = {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()}
    assert modes == {"e.ply": 0o640, "e.mlx": 0o640, "v.html": 0o640}, modes


@pytest.mark.parametrize("make", ["mesh", "generate"])
def test_progress_lines_are_written_whole(monkeypatch, make):
    """Each progress line goes out in one write with its newline: a Ctrl-C between print()'s
    two writes (text, then newline) glued the interruption's line onto the stage's line."""
    import argparse

    from torus_core.commands import generate, mesh

    writes = []

    class Recorder:
        def write(self, text):
            writes.append(text)
            return len(text)

        def flush(self):
            pass

    monkeypatch.setattr(sys, "stderr", Recorder())
    if make == "mesh":
        report = mesh._Progress("lines")
        for stage in ("graph", "cycles", "done"):
            report(stage, 0.5)
    else:
        report = generate._progress(argparse.Namespace(progress=True))
        report("propagating", 0.25)
        report("sampling", 0.75)
    assert len(writes) == 2 and all(w.endswith("\n") and w.count("\n") == 1 for w in writes), writes
