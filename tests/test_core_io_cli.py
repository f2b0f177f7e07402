"""Files and the command line (issue 2, "Files and the command line")."""
import json
import subprocess
import sys

import numpy as np
import pytest

from torus_core import FileFormatError, read_mesh, read_points, validate, write_mesh
from torus_core.cli import main
from torus_core.io import read_ply, write_points

from _clouds import cloud, meshed

SIX = ["x", "y", "z", "vx", "vy", "vz"]


@pytest.fixture(scope="module")
def six_csv(tmp_path_factory):
    p, _, c, _ = cloud("flat6", 800)
    p = p / [1, 1, 1, 1e4, 1e4, 1e4]  # comparable units: no scaling needed
    path = tmp_path_factory.mktemp("csv") / "states.csv"
    write_points(path, p, c)
    return path, p


def test_read_points_formats_agree(tmp_path):
    p, _, c, _ = cloud("clifford", 100)
    write_points(tmp_path / "a.csv", p, c)
    np.savetxt(tmp_path / "b.txt", p)  # whitespace, no header
    np.savetxt(tmp_path / "c.tsv", p, delimiter="\t", header="\t".join(c), comments="")
    np.save(tmp_path / "d.npy", p)
    np.savez(tmp_path / "e.npz", points=p, columns=np.array(c))
    np.savez(tmp_path / "f.npz", p)
    for name, cols in [("a.csv", c), ("b.txt", [f"dim_{i}" for i in range(4)]), ("c.tsv", c),
                       ("d.npy", [f"dim_{i}" for i in range(4)]), ("e.npz", c),
                       ("f.npz", [f"dim_{i}" for i in range(4)])]:
        q, qc = read_points(tmp_path / name)
        assert np.allclose(q, p, rtol=0, atol=1e-15), name
        assert qc == cols, name


@pytest.mark.parametrize("content,match", [
    ("x,y,z\n1,2,3\n4,5\n", r"data row 2 \(file line 3\): 2 values where the header has 3"),
    ("x,y,z\n1,2,3\n4,five,6\n", r"data row 2 \(file line 3\), column 2: 'five' is not a number"),
    ("# comment\nx,y,z\n\n1,2,3\n4,5\n", r"data row 2 \(file line 5\): 2 values"),
    ("1,2,3\n4,5\n", r"data row 2 \(file line 2\): 2 values where the first row has 3"),
    ("", "no data rows"),
    ("x,y,z\n", "header but no data rows"),
])
def test_bad_text_files(tmp_path, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(FileFormatError, match=match):
        read_points(path)


def test_unreadable_and_wrong_shaped_files(tmp_path):
    (tmp_path / "junk.npy").write_bytes(b"\x00\x01garbage")
    with pytest.raises(FileFormatError, match="not a readable .npy"):
        read_points(tmp_path / "junk.npy")
    np.save(tmp_path / "flat.npy", np.arange(10.0))
    with pytest.raises(FileFormatError, match="2D table"):
        read_points(tmp_path / "flat.npy")
    np.savez(tmp_path / "two.npz", a=np.zeros((3, 3)), b=np.zeros((4, 3)))
    with pytest.raises(FileFormatError, match="name the point array 'points'"):
        read_points(tmp_path / "two.npz")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(FileFormatError, match="not a text file"):
        read_points(tmp_path / "bin.csv")
    with pytest.raises(FileFormatError, match="no such file"):
        read_points(tmp_path / "missing.csv")
    (tmp_path / "trunc.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n"
                                         b"property float x\nend_header\n\x00\x00")
    with pytest.raises(FileFormatError, match="truncated"):
        read_points(tmp_path / "trunc.ply")


def test_mesh_files_round_trip_exactly(tmp_path):
    _, _, mesh = meshed("flat6", 500)
    for name, kw in [("m.npz", {}), ("m.ply", {}), ("a.ply", {"ascii": True})]:
        write_mesh(tmp_path / name, mesh, projection="x,vy,z", **kw)
        back = read_mesh(tmp_path / name)
        assert back.columns == mesh.columns
        assert np.array_equal(back.faces, mesh.faces)
        if name == "a.ply":
            assert np.allclose(back.vertices, mesh.vertices, rtol=1e-15, atol=0)
        else:
            assert np.array_equal(back.vertices, mesh.vertices)  # binary doubles: exact
        assert np.allclose(back.uv, mesh.uv, atol=1e-15)
        assert np.array_equal(back.toroidal_cycle, mesh.toroidal_cycle)
    ply = read_ply(tmp_path / "m.ply")
    # x, y, z hold the projection; the original y survives under its own property
    assert np.allclose(ply["properties"]["y"], mesh.vertices[:, 4], rtol=1e-6)
    assert np.array_equal(ply["properties"]["y_data"], mesh.vertices[:, 1])
    write_mesh(tmp_path / "m.obj", mesh)
    text = (tmp_path / "m.obj").read_text()
    assert text.count("\nv ") == mesh.n_vertices and text.count("\nf ") == len(mesh.faces)


def test_ply_loads_in_trimesh_and_meshio(tmp_path):
    trimesh = pytest.importorskip("trimesh", reason="test extra")
    meshio = pytest.importorskip("meshio", reason="test extra")
    _, _, mesh = meshed("flat6", 500)
    write_mesh(tmp_path / "m.ply", mesh)
    t = trimesh.load(tmp_path / "m.ply", process=False)
    assert len(t.vertices) == mesh.n_vertices and len(t.faces) == len(mesh.faces)
    assert np.allclose(t.vertices, mesh.vertices[:, :3], rtol=1e-6)
    assert t.is_watertight
    m = meshio.read(tmp_path / "m.ply")
    assert np.allclose(m.point_data["vz"], mesh.vertices[:, 5])
    assert m.cells_dict["triangle"].shape == mesh.faces.shape


def test_cli_mesh_writes_ply_with_all_six_columns(six_csv, tmp_path):
    path, pts = six_csv
    out = tmp_path / "torus.ply"
    report = tmp_path / "r.json"
    assert main(["mesh", str(path), "-o", str(out), "--report", str(report), "--quiet"]) == 0
    ply = read_ply(out)
    props = ply["properties"]
    for j, name in enumerate(SIX):
        stored = props[name + "_data"] if name in ("x", "y", "z") else props[name]
        assert np.allclose(stored, pts[:, j], rtol=0, atol=1e-12), name
    # x, y, z are the default projection: the first three columns
    assert np.allclose(props["x"], pts[:, 0], rtol=1e-6)
    assert ply["columns"] == SIX
    r = validate(ply["points"], ply["faces"])
    assert r.is_torus
    rep = json.loads(report.read_text())
    assert rep["n_vertices"] == 800 and rep["diagnostics"]["validation"]["is_torus"]


def test_cli_check_and_errors(six_csv, tmp_path, capsys):
    path, _ = six_csv
    out = tmp_path / "t.npz"
    assert main(["mesh", str(path), "-o", str(out), "--project", "x,vy,z", "--quiet"]) == 0
    assert main(["check", str(out)]) == 0
    assert "closed genus-1 torus on all vertices: yes" in capsys.readouterr().out
    # errors: one line on stderr, exit status 2, no output file
    bad = tmp_path / "nan.csv"
    bad.write_text("x,y,z\n" + "1,2,nan\n" * 60)
    target = tmp_path / "never.ply"
    assert main(["mesh", str(bad), "-o", str(target), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("torus-mesh: error:") and "NaN" in err and len(err.splitlines()) == 1
    assert not target.exists()
    assert main(["mesh", str(path), "-o", str(target), "--project", "x,q,z"]) == 2
    assert "unknown coordinate 'q'" in capsys.readouterr().err
    assert not target.exists()
    # the input is never overwritten
    before = path.read_bytes()
    assert main(["mesh", str(path), "-o", str(path)]) == 2
    assert path.read_bytes() == before


def test_console_script_runs_demo(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "torus_core.cli", "demo", "--out", str(tmp_path),
                           "--n", "1200", "--quiet"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    for name in ("torus.ply", "torus.npz", "report.json"):
        assert (tmp_path / name).stat().st_size > 0
    mesh = read_mesh(tmp_path / "torus.npz")
    assert validate(mesh.vertices, mesh.faces).is_torus
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["n_vertices"] == mesh.n_vertices


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cli_mesh_takes_a_column_named_t_as_time_not_geometry(tmp_path, capsys, seed):
    # a generator CSV with --extra-columns: states, a numerically constant invariant and the
    # sample times; t grows without bound, so as an eighth coordinate it would not be a torus
    p, _, c, _ = cloud("flat6", 800, seed=seed)
    p = p / [1, 1, 1, 1e4, 1e4, 1e4]
    rng = np.random.default_rng(seed)
    invariant = 3.0 + 1e-14 * rng.standard_normal(len(p))
    t = np.arange(len(p)) * 0.37
    path = tmp_path / "gen.csv"
    write_points(path, np.column_stack([p, invariant, t]), c + ["jacobi", "t"])
    assert main(["mesh", str(path), "-o", str(tmp_path / "m.npz")]) == 0
    assert "'t' is taken as the time column" in capsys.readouterr().err
    m = read_mesh(tmp_path / "m.npz")
    assert m.columns == c + ["jacobi"] and m.time_column == "t"
    np.testing.assert_array_equal(m.data["t"], t[m.input_index])
    assert validate(m.vertices, m.faces).is_torus
    # --time-column "" makes t a coordinate again: then the cloud is no torus and is refused
    assert main(["mesh", str(path), "-o", str(tmp_path / "n.npz"), "--time-column", "",
                 "--quiet"]) == 2
    assert not (tmp_path / "n.npz").exists()
