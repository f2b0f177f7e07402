"""The CLI a new user meets (issue 17): --cycles, the projection recorded at mesh time as the
default of render / view / export-meshlab, progress output, and help for every option."""
import argparse
import re
import subprocess
import sys

import pytest

from torus_core import read_mesh
from torus_core.cli import build_parser, main
from torus_core.datasets import flat_torus
from torus_core.io import write_points

SIX = ["x", "y", "z", "vx", "vy", "vz"]


@pytest.fixture(scope="module")
def six_csv(tmp_path_factory):
    # unequal radii per plane, so that (x, y, z) and (x, vy, z) are different pictures
    p, _, _ = flat_torus(700, dim=6, scale=[1.0, 1.0, 0.7, 0.7, 0.5, 0.5], seed=2)
    path = tmp_path_factory.mktemp("cli") / "states.csv"
    write_points(path, p, SIX)
    return path


@pytest.fixture(scope="module")
def projected_meshes(six_csv):
    """The cloud meshed with --project x,vy,z (PLY and NPZ) and with the default (x, y, z)."""
    d = six_csv.parent
    for name, extra in (("xvyz.ply", ["--project", "x,vy,z"]),
                        ("xvyz.npz", ["--project", "x,vy,z"]), ("plain.npz", [])):
        assert main(["mesh", str(six_csv), "-o", str(d / name), "--quiet", "--cycles", "exact",
                     *extra]) == 0
    return d


def test_mesh_cycles_exact_and_fast_from_the_cli(six_csv, tmp_path, capsys):
    for mode in ("exact", "fast"):
        out = tmp_path / f"{mode}.npz"
        assert main(["mesh", str(six_csv), "-o", str(out), "--cycles", mode]) == 0
        mesh = read_mesh(out)
        assert mesh.diagnostics["cycles"] == mode
        assert len(mesh.faces) == 2 * mesh.n_vertices  # a closed torus on every point
    err = capsys.readouterr().err
    # not a terminal: no progress lines, one closing line with the per-stage seconds
    assert err.count("\n") == 2 and "took" not in err
    assert "cycles " in err and "genus 1 in" in err
    assert main(["mesh", str(six_csv), "-o", str(tmp_path / "x.npz"), "--cycles", "slow"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid choice: 'slow'" in err[0]


def test_progress_lines_name_finished_stages_when_asked(six_csv, tmp_path, capsys):
    assert main(["mesh", str(six_csv), "-o", str(tmp_path / "p.npz"), "--progress"]) == 0
    lines = capsys.readouterr().err.strip().splitlines()
    stages = [ln.split()[1] for ln in lines if " took " in ln]
    assert stages[0] == "graph" and "cycles" in stages and stages[-1] == "validation"
    assert main(["mesh", str(six_csv), "-o", str(tmp_path / "q.npz"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_projection_is_recorded_in_ply_and_npz(projected_meshes):
    for name in ("xvyz.ply", "xvyz.npz"):
        assert read_mesh(projected_meshes / name).projection == "x,vy,z", name
    assert read_mesh(projected_meshes / "plain.npz").projection == "0,1,2"


@pytest.mark.parametrize("name", ["xvyz.ply", "xvyz.npz"])
def test_render_defaults_to_the_recorded_projection(projected_meshes, tmp_path, name):
    pytest.importorskip("matplotlib")
    src = projected_meshes / name
    args = ["--size", "320x240", "--dataset", "t", "--title", "t"]
    assert main(["render", str(src), "-o", str(tmp_path / "default.png"), *args]) == 0
    assert main(["render", str(src), "-o", str(tmp_path / "chosen.png"), "--project", "x,vy,z",
                 *args]) == 0
    assert main(["render", str(src), "-o", str(tmp_path / "xyz.png"), "--project", "x,y,z",
                 *args]) == 0
    default = (tmp_path / "default.png").read_bytes()
    assert default == (tmp_path / "chosen.png").read_bytes()
    assert default != (tmp_path / "xyz.png").read_bytes()  # the comparison can tell them apart


def test_view_and_export_meshlab_default_to_the_recorded_projection(projected_meshes, tmp_path):
    src = projected_meshes / "xvyz.npz"
    assert main(["view", str(src), "-o", str(tmp_path / "default.html")]) == 0
    assert main(["view", str(src), "-o", str(tmp_path / "chosen.html"), "--project",
                 "x,vy,z"]) == 0
    assert main(["view", str(src), "-o", str(tmp_path / "xyz.html"), "--project", "x,y,z"]) == 0
    default = (tmp_path / "default.html").read_text()
    assert default == (tmp_path / "chosen.html").read_text()
    assert default != (tmp_path / "xyz.html").read_text()
    assert main(["export-meshlab", str(src), "-o", str(tmp_path / "gui.ply")]) == 0
    script = (tmp_path / "gui.mlx").read_text()
    assert "vy" in script and main(["export-meshlab", str(projected_meshes / "plain.npz"), "-o",
                                    str(tmp_path / "plain.ply")]) == 0
    assert script != (tmp_path / "plain.mlx").read_text()


def _parsers(parser, path=()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, path + (name,))


def test_every_command_and_option_has_help():
    parser = build_parser()
    seen = set()
    for path, p in _parsers(parser):
        if path:
            assert p.description, f"torus-mesh {' '.join(path)} has no description"
        for action in p._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            assert action.help and action.help.strip(), \
                f"torus-mesh {' '.join(path)} {action.dest}: no help"
        seen.add(path)
    assert {("mesh",), ("check",), ("demo",), ("render",), ("view",), ("generate",),
            ("export-meshlab",)} <= seen
    text = parser._subparsers._group_actions[0].choices["demo"].format_help()
    text = re.sub(r"-\s+", "-", text)  # argparse wraps lines at hyphens
    for produced in ("torus.ply", "torus.npz", "report.json", "torus-mesh.png",
                     "torus-cycles.png", "torus-viewer.html"):
        assert produced in text


def test_version_does_not_import_scipy_or_the_stages():
    code = ("import sys; from torus_core.cli import main\n"
            "try:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
            "bad = [m for m in ('scipy', 'torus_core.pipeline', 'matplotlib') if m in sys.modules]\n"
            "print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip().endswith("[]"), out
