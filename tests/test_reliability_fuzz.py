"""Fuzz suite of the error promise (issue 12): every command, bad inputs, options and paths.

Each case builds a folder with valid or mutated files (truncations and bit flips of valid CSV,
NPY, NPZ and PLY files at fixed positions, header mutations, extreme values, option mutations,
path faults), runs the command in-process and asserts either the error promise (exit 2, exactly
one ``torus-mesh: error:`` line, no traceback, no file created or changed, inputs byte for byte
the same) or, for input that is still legitimate, a valid result (a closed genus-1 mesh that
``check`` accepts, a picture, a viewer page). Cases marked "either" may go both ways (a flipped
digit is still a number); the others must go the stated way.
"""
import shutil
from pathlib import Path

import numpy as np
import pytest

from torus_core import mesh_torus, read_mesh, validate
from torus_core.io import write_mesh, write_points

from _clouds import cloud
from _promise import assert_error_promise, run_cli, snapshot, temp_files

N = 400  # small clouds keep the suite fast; the promise does not depend on the size


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    """Valid files every case copies from: a cloud in four formats and its mesh in two."""
    d = tmp_path_factory.mktemp("src")
    p, _, c, _ = cloud("clifford", N)
    write_points(d / "cloud.csv", p, c)
    np.save(d / "cloud.npy", p)
    np.savez(d / "cloud.npz", points=p, columns=np.array(c))
    mesh = mesh_torus(p, columns=c)
    write_mesh(d / "mesh.ply", mesh)
    write_mesh(d / "mesh.npz", mesh)
    write_mesh(d / "mesh_ascii.ply", mesh, ascii=True)
    write_mesh(d / "cloud.ply", mesh)  # a PLY read as points (its vertex columns)
    return d


def _flip(data: bytes, frac: float, bit: int) -> bytes:
    i = min(int(frac * len(data)), len(data) - 1)
    b = bytearray(data)
    b[i] ^= 1 << bit
    return bytes(b)


def _copy(src, d, name, data=None, as_name=None):
    target = d / (as_name or name)
    if data is None:
        shutil.copy(src / name, target)
    else:
        target.write_bytes(data(Path(src / name).read_bytes()) if callable(data) else data)
    return target


# --------------------------------------------------------------------------- the cases
# each builder: (src, folder) -> (argv, outputs expected on success)

def mesh_case(name, data=None, extra=(), out="out.ply", as_name=None):
    def build(s, d):
        inp = _copy(s, d, name, data, as_name)
        return ["mesh", inp, "-o", d / out, "--quiet", *extra], [d / out]
    return build


def mesh_cmd(cmd, name="mesh.ply", data=None, extra=(), outputs=(), as_name=None):
    """``cmd MESH EXTRA``; an EXTRA item ``@name`` is the file ``name`` in the case's folder."""
    def build(s, d):
        inp = _copy(s, d, name, data, as_name)
        args = [d / e[1:] if isinstance(e, str) and e.startswith("@") else e for e in extra]
        return [cmd, inp, *args], [d / o for o in outputs]
    return build


def text_cloud(transform):
    """A CSV built from the valid cloud by ``transform(points, columns) -> (text)``."""
    def data(raw):
        lines = raw.decode().splitlines()
        return transform(lines).encode()
    return data


def _csv_with(header=None, scale_col=None, value=None, drop_cols=None):
    def transform(lines):
        head, rows = lines[0], [ln.split(",") for ln in lines[1:]]
        if header is not None:
            head = header
        if value is not None:
            rows[7][1] = value
        if drop_cols is not None:
            head = ",".join(head.split(",")[:drop_cols])
            rows = [r[:drop_cols] for r in rows]
        return "\n".join([head] + [",".join(r) for r in rows]) + "\n"
    return text_cloud(transform)


def _csv_scaled(factor):
    """The valid CSV with every value multiplied by ``factor``."""
    def transform(lines):
        rows = [",".join(f"{float(t) * factor:.17g}" for t in ln.split(",")) for ln in lines[1:]]
        return "\n".join([lines[0]] + rows) + "\n"
    return text_cloud(transform)


def _npy_of(array_fn):
    def data(raw):
        import io

        p = np.load(io.BytesIO(raw))
        buf = io.BytesIO()
        np.save(buf, array_fn(p))
        return buf.getvalue()
    return data


def _npz_of(**arrays_fn):
    def data(raw):
        import io

        with np.load(io.BytesIO(raw)) as z:
            d = {k: z[k] for k in z.files}
        for k, fn in arrays_fn.items():
            if fn is None:
                d.pop(k, None)
            else:
                d[k] = fn(d)
        buf = io.BytesIO()
        np.savez(buf, **d)
        return buf.getvalue()
    return data


def _ply_header_edit(old: bytes, new: bytes):
    def data(raw):
        assert old in raw
        return raw.replace(old, new, 1)
    return data


CASES = []


def case(id_, expect, build):
    CASES.append(pytest.param(build, expect, id=id_))


# --- mesh: truncations and bit flips of each input format
for fmt in ("csv", "npy", "npz", "ply"):
    for frac in (0.0, 0.02, 0.5):
        case(f"mesh-{fmt}-truncated-{frac}", "error",
             mesh_case(f"cloud.{fmt}", lambda raw, f=frac: raw[:int(f * len(raw))]))
for fmt, flips in (("csv", [(0.001, 5), (0.01, 6), (0.4, 4), (0.7, 0)]),
                   ("npy", [(0.0, 1), (0.05, 3), (0.06, 6)]),
                   ("npz", [(0.0, 0), (0.3, 2), (0.97, 5)]),
                   ("ply", [(0.0, 1), (0.005, 2), (0.02, 5)])):
    for frac, bit in flips:
        case(f"mesh-{fmt}-bitflip-{frac}-{bit}", "either",
             mesh_case(f"cloud.{fmt}", lambda raw, f=frac, b=bit: _flip(raw, f, b)))
case("mesh-csv-cut-mid-row", "error", mesh_case("cloud.csv", lambda raw: raw[:raw.rindex(b",")]))
# --- header mutations
case("mesh-csv-duplicate-columns", "error", mesh_case("cloud.csv", _csv_with(header="x,x,y,y")))
case("mesh-csv-colliding-columns", "error", mesh_case("cloud.csv", _csv_with(header="a b,a_b,c,d")))
case("mesh-csv-x-and-x_data", "error", mesh_case("cloud.csv", _csv_with(header="x,x_data,c,d")))
case("mesh-csv-colliding-columns-npz-output", "ok",
     mesh_case("cloud.csv", _csv_with(header="a b,a_b,c,d"), out="out.npz"))
case("mesh-csv-column-named-end_header", "ok",
     mesh_case("cloud.csv", _csv_with(header="end_header,b,c,d")))
case("mesh-csv-header-shorter", "error", mesh_case("cloud.csv", _csv_with(header="a,b,c")))
case("mesh-csv-one-column", "error", mesh_case("cloud.csv", _csv_with(drop_cols=1)))
case("mesh-csv-two-columns", "error", mesh_case("cloud.csv", _csv_with(drop_cols=2)))
case("mesh-csv-not-utf8", "error", mesh_case("cloud.csv", lambda raw: b"\xff\xfe" + raw))
for value in ("1e160", "-1e200", "1e300", "nan", "inf", "abc", "0x12", ""):
    case(f"mesh-csv-value-{value or 'empty'}", "error",
         mesh_case("cloud.csv", _csv_with(value=value)))
case("mesh-csv-tiny-extent", "error", mesh_case("cloud.csv", _csv_scaled(1e-200)))
case("mesh-csv-scaled-1e100", "either",  # floating-point warnings must not add stderr lines
     mesh_case("cloud.csv", _csv_scaled(1e100)))
case("mesh-npy-complex", "error", mesh_case("cloud.npy", _npy_of(lambda p: p.astype(complex))))
case("mesh-npy-1d", "error", mesh_case("cloud.npy", _npy_of(lambda p: p[:, 0])))
case("mesh-npy-3d", "error", mesh_case("cloud.npy", _npy_of(lambda p: p[None])))
case("mesh-npy-bool", "error", mesh_case("cloud.npy", _npy_of(lambda p: p > 0)))
case("mesh-npy-two-columns", "error", mesh_case("cloud.npy", _npy_of(lambda p: p[:, :2])))
case("mesh-npy-1e300", "error", mesh_case("cloud.npy", _npy_of(lambda p: p * 1e300)))
case("mesh-npz-two-arrays", "error", mesh_case("cloud.npz", _npz_of(
    points=None, a=lambda d: np.zeros((5, 3)), b=lambda d: np.zeros((6, 3)))))
case("mesh-npz-duplicate-columns", "error", mesh_case("cloud.npz", _npz_of(
    columns=lambda d: np.array(["a", "b", "a", "c"]))))
for old, new, tag in ((b"element vertex 400", b"element vertex abc", "count-abc"),
                      (b"element vertex 400", b"element vertex", "count-missing"),
                      (b"element vertex 400", b"element vertex -4", "count-negative"),
                      (b"element vertex 400", b"element vertex 999999", "count-too-big"),
                      (b"property double u", b"property quad u", "unknown-type"),
                      (b"list uchar int", b"list uchar float", "float-list"),
                      (b"list uchar int", b"list uchar", "short-list"),
                      (b"format binary_little_endian", b"format binary_middle_endian", "format"),
                      (b"end_header", b"end_headr", "no-end")):
    case(f"mesh-ply-header-{tag}", "error", mesh_case("cloud.ply", _ply_header_edit(old, new)))
case("mesh-ply-end_header-in-comment", "ok", mesh_case("cloud.ply", _ply_header_edit(
    b"comment generated by torus-mesh", b"comment see end_header below")))
# --- option mutations
for extra, expect in ((["--k", "0"], "error"), (["--k", "2"], "error"), (["--k", "100"], "error"),
                      (["--k", "abc"], "error"), (["--k", "1.5"], "error"),
                      (["--seed", "-1"], "error"), (["--seed", "abc"], "error"),
                      (["--scale", "bogus"], "error"), (["--scale", "1,2"], "error"),
                      (["--project", "x1,x1,y1"], "error"), (["--project", "0,1,9"], "error"),
                      (["--project", "x1,y1"], "error"), (["--triangulation", "voronoi"], "error"),
                      (["--header", "maybe"], "error"), (["--delimiter", ";"], "error"),
                      (["--bogus"], "error"), (["--seed", "3", "--k", "12"], "ok")):
    case("mesh-option-" + "_".join(extra).lstrip("-"), expect, mesh_case("cloud.csv", extra=extra))
case("mesh-output-suffix", "error", mesh_case("cloud.csv", out="out.txt"))


# --- path faults
def paths_case(make):
    def build(s, d):
        shutil.copy(s / "cloud.csv", d / "in.csv")
        return make(d), []
    return build


def _mkdir(d, *names):
    for n in names:
        (d / n).mkdir()
    return d


case("path-report-equals-output", "error", paths_case(
    lambda d: ["mesh", d / "in.csv", "-o", d / "out.ply", "--report", d / "out.ply"]))
case("path-report-equals-input", "error", paths_case(
    lambda d: ["mesh", d / "in.csv", "-o", d / "out.ply", "--report", d / "in.csv"]))
case("path-report-missing-folder", "error", paths_case(
    lambda d: ["mesh", d / "in.csv", "-o", d / "out.ply", "--report", d / "nodir" / "r.json"]))
case("path-output-equals-input", "error", paths_case(
    lambda d: ["mesh", d / "in.csv", "-o", d / "in.csv.ply", "--report", d / "in.csv"]))
case("path-output-is-folder", "error", paths_case(
    lambda d: ["mesh", d / "in.csv", "-o", _mkdir(d, "o.ply") / "o.ply"]))
case("path-output-parent-is-file", "error", paths_case(
    lambda d: ["mesh", d / "in.csv", "-o", d / "in.csv" / "o.ply"]))
case("path-input-missing", "error", paths_case(lambda d: ["mesh", d / "no.csv", "-o", d / "o.ply"]))
case("path-input-is-folder", "error", paths_case(
    lambda d: ["mesh", _mkdir(d, "f.csv") / "f.csv", "-o", d / "o.ply"]))
case("path-demo-out-is-file", "error", paths_case(lambda d: ["demo", "--out", d / "in.csv"]))
case("path-demo-parent-is-file", "error", paths_case(
    lambda d: ["demo", "--out", d / "in.csv" / "sub", "--n", "300"]))
case("path-no-command", "error", paths_case(lambda d: []))
case("path-unknown-command", "error", paths_case(lambda d: ["meshh", d / "in.csv"]))
case("path-mesh-missing-output", "error", paths_case(lambda d: ["mesh", d / "in.csv"]))

# --- check / render / view / export-meshlab on damaged meshes
MESH_COMMANDS = {
    "check": ([], []),
    "render": (["-o", "@r.png"], ["r.png"]),
    "view": (["-o", "@v.html"], ["v.html"]),
    "export-meshlab": (["-o", "@e.ply"], ["e.ply", "e.mlx"]),
}


def _faces4(d):
    return np.c_[d["faces"], d["faces"][:, :1]]


def _nan_vertex(d):
    v = d["vertices"].copy()
    v[5, 1] = np.nan
    return v


def _bad_index(d):
    f = d["faces"].copy()
    f[3, 2] = len(d["vertices"]) + 7
    return f


for cmd, (extra, outs) in MESH_COMMANDS.items():
    case(f"{cmd}-ply-truncated", "error", mesh_cmd(cmd, data=lambda raw: raw[:len(raw) // 2],
                                                  extra=extra, outputs=outs))
    case(f"{cmd}-ply-header-count-abc", "error", mesh_cmd(
        cmd, data=_ply_header_edit(b"element face", b"element face abc\ncomment"), extra=extra,
        outputs=outs))
    case(f"{cmd}-ply-unknown-list-type", "error", mesh_cmd(
        cmd, data=_ply_header_edit(b"list uchar int", b"list uchar float32x"), extra=extra,
        outputs=outs))
    case(f"{cmd}-npz-faces-4-columns", "error", mesh_cmd(
        cmd, "mesh.npz", data=_npz_of(faces=_faces4), extra=extra, outputs=outs))
    case(f"{cmd}-npz-nan-vertex", "error", mesh_cmd(
        cmd, "mesh.npz", data=_npz_of(vertices=_nan_vertex), extra=extra, outputs=outs))
    case(f"{cmd}-npz-face-index-out-of-range", "error", mesh_cmd(
        cmd, "mesh.npz", data=_npz_of(faces=_bad_index), extra=extra, outputs=outs))
    case(f"{cmd}-npz-bitflip", "either", mesh_cmd(
        cmd, "mesh.npz", data=lambda raw: _flip(raw, 0.5, 3), extra=extra, outputs=outs))
    case(f"{cmd}-ascii-ply-bitflip", "either", mesh_cmd(
        cmd, "mesh_ascii.ply", data=lambda raw: _flip(raw, 0.6, 4), extra=extra, outputs=outs))
    case(f"{cmd}-end_header-column", "ok", mesh_cmd(
        cmd, "mesh.npz", data=_npz_of(columns=lambda d: np.array(["end_header", "b", "c", "d"])),
        extra=extra, outputs=outs))
case("check-npz-no-faces", "error", mesh_cmd("check", "mesh.npz", data=_npz_of(faces=None)))
case("check-obj", "error", mesh_cmd("check", "mesh.ply", as_name="mesh.obj"))
case("render-size-0x0", "error", mesh_cmd("render", extra=["-o", "@r.png", "--size", "0x0"]))
case("render-size-abc", "error", mesh_cmd("render", extra=["-o", "@r.png", "--size", "abc"]))
case("render-dpi-0", "error", mesh_cmd("render", extra=["-o", "@r.png", "--dpi", "0"]))
case("render-view-abc", "error", mesh_cmd("render", extra=["-o", "@r.png", "--view", "abc"]))
case("render-style", "error", mesh_cmd("render", extra=["-o", "@r.png", "--style", "wire"]))
case("render-suffix", "error", mesh_cmd("render", extra=["-o", "@r.txt"]))
case("render-project-twice", "error", mesh_cmd("render", extra=["-o", "@r.png", "--project", "0,0,1"]))
case("render-output-is-input", "error", mesh_cmd("render", extra=["-o", "@mesh.ply"]))
case("view-project-pca", "error", mesh_cmd("view", extra=["-o", "@v.html", "--project", "pca"]))
case("view-suffix", "error", mesh_cmd("view", extra=["-o", "@v.txt"]))
case("view-default-output-is-folder", "error", lambda s, d: (
    ["view", _copy(s, _mkdir(d, "mesh.html"), "mesh.ply")], []))
case("export-meshlab-mlx-is-folder", "error", lambda s, d: (
    ["export-meshlab", _copy(s, _mkdir(d, "e.mlx"), "mesh.ply"), "-o", d / "e.ply"], []))
case("export-meshlab-output-is-input", "error", mesh_cmd("export-meshlab", extra=["-o", "@mesh.ply"]))
case("export-meshlab-columns-unknown", "error", mesh_cmd(
    "export-meshlab", extra=["-o", "@e.ply", "--columns", "x1,y1,nope"]))
case("export-meshlab-columns-too-few", "error", mesh_cmd(
    "export-meshlab", extra=["-o", "@e.ply", "--columns", "x1,y1"]))
case("export-meshlab-project-twice", "error", mesh_cmd(
    "export-meshlab", extra=["-o", "@e.ply", "-p", "x1,x1,y1"]))
case("export-meshlab-second-script-folder", "error", lambda s, d: (
    ["export-meshlab", _copy(s, _mkdir(d, "e.x1_y1_x2.mlx"), "mesh.ply"), "-o", d / "e.ply",
     "-p", "x1,y1,y2", "-p", "x1,y1,x2"], []))


# --- generate
def gen_case(*args, outputs=()):
    def build(s, d):
        return ["generate", *[d / a if a.startswith("OUT") else a for a in args]], \
            [d / o for o in outputs]
    return build


case("generate-ok", "ok", gen_case("synthetic", "--n", "300", "-o", "OUT.csv",
                                   outputs=["OUT.csv", "OUT.csv.json", "OUT.angles.csv"]))
case("generate-n-negative", "error", gen_case("synthetic", "--n", "-5", "-o", "OUT.csv"))
case("generate-suffix", "error", gen_case("synthetic", "--n", "300", "-o", "OUT.xyz"))
case("generate-odd-dim", "error", gen_case("synthetic", "--shape", "flat", "--dim", "5", "-o",
                                           "OUT.csv"))
case("generate-amplitudes", "error", gen_case("standard-map", "--amplitudes", "a,b", "-o", "OUT.csv"))
case("generate-no-dataset", "error", gen_case())
case("generate-unknown-dataset", "error", gen_case("spheres", "-o", "OUT.csv"))


def _generate_into_folder_clash(folder_name):
    def build(s, d):
        _mkdir(d, folder_name)
        return ["generate", "synthetic", "--n", "300", "-o", d / "g.csv"], []
    return build


case("generate-metadata-path-is-folder", "error", _generate_into_folder_clash("g.csv.json"))
case("generate-angles-path-is-folder", "error", _generate_into_folder_clash("g.angles.csv"))
case("demo-ok", "ok", lambda s, d: (["demo", "--n", "500", "--quiet", "--out", d / "demo"],
                                     [d / "demo" / f for f in ("torus.ply", "torus.npz",
                                                               "report.json")]))


def _valid_outputs(argv, outputs, run):
    """What a successful run must have produced."""
    cmd = argv[0]
    if cmd == "check":
        assert run.rc in (0, 1) and ("torus" in run.out.lower()), run
        return
    assert run.rc == 0, run
    for o in outputs:
        assert Path(o).is_file() and Path(o).stat().st_size > 0, o
    if cmd == "mesh":
        mesh = read_mesh(outputs[0])
        report = validate(mesh.vertices, mesh.faces)
        assert report.is_torus and report.genus == 1, report.summary()
        assert mesh.n_vertices >= N * 0.9
    if cmd == "export-meshlab":
        assert read_mesh(outputs[0]).n_vertices > 0


@pytest.mark.parametrize("build,expect", CASES)
def test_error_promise(src, tmp_path, build, expect):
    argv, outputs = build(src, tmp_path)
    if argv[:1] == ["render"] and expect != "error":
        pytest.importorskip("matplotlib")
    before = snapshot(tmp_path)
    run = run_cli(argv)
    assert not temp_files(tmp_path), temp_files(tmp_path)
    failed = run.rc == 2 or (argv and argv[0] != "check" and run.rc != 0)
    if expect == "error" or (expect == "either" and failed):
        assert_error_promise(run, before, tmp_path)
        return
    _valid_outputs(argv, outputs, run)
    after = snapshot(tmp_path)
    # inputs unchanged: every file that was there is still byte for byte the same
    assert {k: v for k, v in after.items() if k in before} == before
    created = set(after) - set(before)
    expected = {str(Path(o).relative_to(tmp_path)) for o in outputs}
    if argv[0] == "demo":  # its folder, and its pictures when matplotlib is installed
        expected |= {"demo/", "demo/torus-mesh.png", "demo/torus-cycles.png",
                     "demo/torus-viewer.html"}
    assert created <= expected, created


def test_suite_covers_every_command():
    assert len(CASES) >= 60
    ids = " ".join(c.id for c in CASES)
    for cmd in ("mesh", "check", "demo", "generate", "render", "view", "export-meshlab"):
        assert cmd in ids
