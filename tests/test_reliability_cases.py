"""Every case listed in issue 12, one test each (the fuzz suite and the fault tests cover the
rest of the space): the CLI keeps the error promise and the Python API raises only
TorusMeshError subclasses for bad input."""
import importlib.util
import os
import pathlib
import re

import numpy as np
import pytest

from torus_core import (InputError, NotATorusError, TorusMeshError, mesh_torus,
                        read_mesh, validate)
from torus_core.io import (AtomicWriter, OutputSet, json_default, read_ply, write_mesh,
                           write_points)
from torus_core.pipeline import MAX_K

from _clouds import cloud
from _promise import (PREVIOUS, assert_error_promise, run_cli, snapshot, temp_files,
                      write_inputs)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("cases")
    return (d, *write_inputs(d))


@pytest.fixture
def work(base, tmp_path):
    """A folder with in.csv, mesh.npz, mesh.ply and a previous out.ply."""
    d = base[0]
    for name in ("in.csv", "mesh.npz", "mesh.ply"):
        (tmp_path / name).write_bytes((d / name).read_bytes())
    (tmp_path / "out.ply").write_bytes(PREVIOUS)
    return tmp_path


def _promise(work, argv, match=None):
    before = snapshot(work)
    run = run_cli(argv)
    assert_error_promise(run, before, work, match)
    assert (work / "out.ply").read_bytes() == PREVIOUS
    return run


# --------------------------------------------------------------------------- data loss

def test_report_equal_to_output_is_refused(work):
    _promise(work, ["mesh", work / "in.csv", "-o", work / "out.ply", "--report",
                    work / "out.ply"], "same file")


def test_report_in_missing_folder_writes_no_mesh(work):
    _promise(work, ["mesh", work / "in.csv", "-o", work / "out.ply", "--report",
                    work / "nodir" / "r.json"], "nodir: output folder does not exist")


def test_report_over_the_input_is_refused(work):
    _promise(work, ["mesh", work / "in.csv", "-o", work / "out.ply", "--report",
                    work / "in.csv"], "refusing to overwrite the input")


def test_export_meshlab_with_mlx_folder_writes_no_ply(work):
    (work / "e.mlx").mkdir()
    _promise(work, ["export-meshlab", work / "mesh.npz", "-o", work / "e.ply"],
             "e.mlx: is a folder")


def test_column_named_end_header_round_trips(base, work):
    _, p, _, _ = base
    write_points(work / "eh.csv", p, ["end_header", "b", "c", "d"])
    assert run_cli(["mesh", work / "eh.csv", "-o", work / "eh.ply", "--quiet"]).rc == 0
    ply = read_ply(work / "eh.ply")
    assert ply["columns"] == ["end_header", "b", "c", "d"]
    assert np.array_equal(ply["points"], p)
    assert run_cli(["check", work / "eh.ply"]).rc == 0
    if importlib.util.find_spec("matplotlib"):
        assert run_cli(["render", work / "eh.ply", "-o", work / "eh.png"]).rc == 0
    assert run_cli(["view", work / "eh.ply", "-o", work / "eh.html"]).rc == 0
    assert run_cli(["export-meshlab", work / "eh.ply", "-o", work / "ml.ply"]).rc == 0
    assert read_mesh(work / "ml.ply").columns == ["end_header", "b", "c", "d"]


@pytest.mark.parametrize("suffix", [".ply", ".npz"])
def test_check_on_a_nan_vertex_is_an_error(base, work, suffix):
    mesh = base[3]
    v = mesh.vertices.copy()
    v[11, 2] = np.nan
    bad = type(mesh)(vertices=v, faces=mesh.faces, uv=mesh.uv, columns=mesh.columns,
                     toroidal_cycle=mesh.toroidal_cycle, poloidal_cycle=mesh.poloidal_cycle)
    write_mesh(work / f"nan{suffix}", bad)
    run = _promise(work, ["check", work / f"nan{suffix}"], "NaN or infinite .*vertex 11")
    assert "yes" not in run.out


# --------------------------------------------------------------------------- tracebacks

def test_output_naming_a_folder_leaves_no_temporary_file(work):
    (work / "o.ply").mkdir()
    _promise(work, ["mesh", work / "in.csv", "-o", work / "o.ply", "--quiet"], "is a folder")
    assert not temp_files(work)


def test_output_parent_is_a_file(work):
    _promise(work, ["mesh", work / "in.csv", "-o", work / "in.csv" / "o.ply"], "is a file")


def test_unreadable_input(work, monkeypatch):
    target = work / "in.csv"
    if os.geteuid() == 0:  # root reads anything: make the read fail as it would for a user
        real = pathlib.Path.read_bytes

        def denied(self):
            if self == target:
                raise PermissionError(13, "Permission denied", str(self))
            return real(self)

        monkeypatch.setattr(pathlib.Path, "read_bytes", denied)
    else:
        target.chmod(0)
    try:
        _promise(work, ["mesh", target, "-o", work / "x.ply"], "cannot read .*Permission denied")
    finally:
        target.chmod(0o644)


def test_demo_out_on_a_file(work):
    _promise(work, ["demo", "--out", work / "in.csv"], "is a file")


@pytest.mark.parametrize("header", ["x,x,y,y", "a b,a_b,c,d"])
def test_duplicate_or_colliding_columns_fail_before_meshing(base, work, monkeypatch, header):
    import torus_core.pipeline

    def never(*a, **k):
        raise AssertionError("meshed before the column names were checked")

    monkeypatch.setattr(torus_core.pipeline, "mesh_torus", never)
    write_points(work / "dup.csv", base[1], header.split(","))
    _promise(work, ["mesh", work / "dup.csv", "-o", work / "out.ply"], "twice|both be stored")


@pytest.mark.parametrize("old,new", [(b"element vertex 400", b"element vertex abc"),
                                     (b"element vertex 400", b"element vertex"),
                                     (b"list uchar int", b"list uchar double")])
@pytest.mark.parametrize("command", ["mesh", "check", "render", "view", "export-meshlab"])
def test_malformed_ply_headers_in_all_five_commands(work, old, new, command):
    raw = (work / "mesh.ply").read_bytes()
    (work / "bad.ply").write_bytes(raw.replace(old, new, 1))
    out = {"mesh": ["-o", work / "o.ply"], "render": ["-o", work / "o.png"],
           "view": ["-o", work / "o.html"], "export-meshlab": ["-o", work / "o.ply"]}
    _promise(work, [command, work / "bad.ply", *out.get(command, [])], "PLY header line")


@pytest.mark.parametrize("factor", [1e160, 1e200, 1e300])
def test_extreme_values(base, work, factor):
    write_points(work / "big.csv", base[1] * factor, base[2])
    _promise(work, ["mesh", work / "big.csv", "-o", work / "out.ply"], "overflow float64")


def test_negative_seed_on_both_paths(work):
    _promise(work, ["mesh", work / "in.csv", "-o", work / "x.ply", "--seed", "-1"],
             "seed must be a non-negative integer")
    p, _, _, _ = cloud("clifford", 5001)  # the fast path (above 5,000 points) checks it too
    with pytest.raises(InputError, match="seed"):
        mesh_torus(p, seed=-1)


def test_faces_with_four_columns_in_check(base, work):
    mesh = base[3]
    np.savez(work / "f4.npz", vertices=mesh.vertices, faces=np.c_[mesh.faces, mesh.faces[:, 0]])
    _promise(work, ["check", work / "f4.npz"], r"faces must have shape \(M, 3\)")


# --------------------------------------------------------------------------- unclear or silent

@pytest.mark.parametrize("d", [1, 2])
def test_one_or_two_columns_need_three_coordinates(base, work, d):
    write_points(work / "few.csv", base[1][:, :d], base[2][:d])
    _promise(work, ["mesh", work / "few.csv", "-o", work / "x.ply"], "needs at least 3 coordinates")
    with pytest.raises(InputError, match="at least 3 coordinates"):
        mesh_torus(base[1][:, :d])


def test_a_stretched_column_or_outliers_are_refused_with_what_was_measured():
    # the wording lives in homology.py; here: refused (or meshed) and, if refused, with numbers
    p, _, _, _ = cloud("clifford", 600)
    stretched = p * [1, 1, 1e6, 1]
    s, _, _, _ = cloud("standard", 600)
    rng = np.random.default_rng(0)
    outliers = np.r_[s, rng.uniform(1.5 * s.min(0), 1.5 * s.max(0), size=(30, 3))]
    for x in (stretched, outliers):
        try:
            mesh = mesh_torus(x)
        except NotATorusError as e:
            assert re.search(r"\d", str(e)), str(e)
        else:
            assert validate(mesh.vertices, mesh.faces).is_torus


def test_argparse_errors_are_one_line(work):
    for argv in (["mesh"], ["mesh", work / "in.csv"], ["--bogus"], ["render", "--size"], []):
        _promise(work, argv)


def test_complex_npy_is_refused(base, work):
    np.save(work / "c.npy", base[1].astype(complex))
    _promise(work, ["mesh", work / "c.npy", "-o", work / "x.ply"], "complex")
    with pytest.raises(InputError, match="complex"):
        mesh_torus(base[1].astype(complex))


def test_projection_naming_a_coordinate_twice_is_refused(work):
    _promise(work, ["mesh", work / "in.csv", "-o", work / "x.ply", "--project", "x1,x1,y1"],
             "names coordinate 'x1' twice")


def test_data_row_counts_data_rows_and_names_the_file_line(work):
    (work / "rows.csv").write_text("# a comment\nx,y,z\n\n1,2,3\n4,5,6\n7,8\n")
    _promise(work, ["mesh", work / "rows.csv", "-o", work / "x.ply"],
             r"data row 3 \(file line 6\): 2 values where the header has 3")


def test_large_k_is_refused_with_the_reason(work):
    # --k 100 on 1,500 points took 103 s; the cycle stage grows like k^2, so above MAX_K the
    # run is refused at once, before the points are read
    _promise(work, ["mesh", work / "in.csv", "-o", work / "x.ply", "--k", "100"],
             f"k = 100 is above {MAX_K}: the cycle stage costs about k\\^2")


# --------------------------------------------------------------------------- the Python API

BAD_CALLS = {
    "points*1e300": lambda p: mesh_torus(p * 1e300),
    "points*-1e160": lambda p: mesh_torus(p * -1e160),
    "seed=-1": lambda p: mesh_torus(p, seed=-1),
    "seed='abc'": lambda p: mesh_torus(p, seed="abc"),
    "seed=1.5": lambda p: mesh_torus(p, seed=1.5),
    "seed=None": lambda p: mesh_torus(p, seed=None),
    "k='10'": lambda p: mesh_torus(p, k="10"),
    "k=10.0": lambda p: mesh_torus(p, k=10.0),
    "k=True": lambda p: mesh_torus(p, k=True),
    "k=[10]": lambda p: mesh_torus(p, k=[10]),
    "k=100": lambda p: mesh_torus(p, k=100),
    "k=-3": lambda p: mesh_torus(p, k=-3),
    "points=strings": lambda p: mesh_torus(p.astype(str).astype(object) + "x"),
    "points=ragged": lambda p: mesh_torus([[1.0, 2.0, 3.0], [1.0, 2.0]]),
    "points=None": lambda p: mesh_torus(None),
    "points=complex": lambda p: mesh_torus(p + 1j),
    "triangulation": lambda p: mesh_torus(p, triangulation="voronoi"),
    "scale": lambda p: mesh_torus(p, scale="bogus"),
    "columns": lambda p: mesh_torus(p, columns=["a", "b"]),
}


@pytest.mark.parametrize("call", list(BAD_CALLS), ids=list(BAD_CALLS))
def test_api_raises_only_torus_mesh_errors(base, call):
    with pytest.raises(TorusMeshError) as info:
        BAD_CALLS[call](base[1])
    # InputError is also a ValueError (documented in docs/errors.md)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)


def test_outputs_are_written_all_or_none(tmp_path):
    (tmp_path / "a.txt").write_bytes(PREVIOUS)
    with pytest.raises(RuntimeError):
        with OutputSet([tmp_path / "a.txt", tmp_path / "b.txt"]):
            with AtomicWriter(tmp_path / "a.txt") as fh:
                fh.write(b"new a")
            with AtomicWriter(tmp_path / "b.txt") as fh:
                fh.write(b"half of b")
                raise RuntimeError("fails mid-write")
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]
    assert (tmp_path / "a.txt").read_bytes() == PREVIOUS
    with OutputSet([tmp_path / "a.txt", tmp_path / "b.txt"]):
        with AtomicWriter(tmp_path / "a.txt") as fh:
            fh.write(b"new a")
        assert (tmp_path / "a.txt").read_bytes() == PREVIOUS  # renamed only at the end
        with AtomicWriter(tmp_path / "b.txt") as fh:
            fh.write(b"new b")
    assert (tmp_path / "a.txt").read_bytes() == b"new a"
    assert (tmp_path / "b.txt").read_bytes() == b"new b"
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.txt"]


def test_json_default_has_one_behaviour():
    import json

    data = {"a": np.float32(1.5), "b": np.arange(3), "c": np.complex128(1 + 2j), "d": 3j,
            "e": np.bool_(True), "f": pathlib.Path("x/y"), "g": {2, 1}}
    assert json.loads(json.dumps(data, default=json_default)) == {
        "a": 1.5, "b": [0, 1, 2], "c": [1.0, 2.0], "d": [0.0, 3.0], "e": True, "f": "x/y",
        "g": [1, 2]}
    with pytest.raises(TypeError, match="not JSON serializable: object"):
        json.dumps({"x": object()}, default=json_default)
