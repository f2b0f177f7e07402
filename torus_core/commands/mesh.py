"""``torus-mesh mesh``, ``torus-mesh check`` and ``torus-mesh demo``."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import InputError

MESH_HELP = "mesh a point cloud (CSV/TSV/TXT, NPY, NPZ or PLY) and write PLY/OBJ/NPZ"


def _parse_scale(text):
    if text in ("auto", "none", "standardize"):
        return text
    try:
        return [float(t) for t in text.split(",")]
    except ValueError:
        raise InputError(f"--scale must be auto, none, standardize or comma-separated weights, not "
                         f"{text!r}") from None


class _Progress:
    """Stage progress on stderr (a tqdm bar when tqdm is installed)."""

    def __init__(self, quiet):
        self.quiet = quiet
        self.bar = None
        self.t0 = time.perf_counter()
        if not quiet and sys.stderr.isatty():
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=100, file=sys.stderr, leave=False,
                                bar_format="torus-mesh {desc:<16} {percentage:3.0f}%|{bar:24}| "
                                           "{elapsed}")
            except ImportError:
                pass

    def __call__(self, stage, fraction):
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.n = int(100 * fraction)
            self.bar.set_description_str(stage)
        else:
            print(f"torus-mesh: {stage} ({time.perf_counter() - self.t0:.1f} s)", file=sys.stderr)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def add_mesh_options(p):
    from ..pipeline import DEFAULT_K

    p.add_argument("--k", type=int, default=None,
                   help=f"neighbours per point in the kNN graph (default: {DEFAULT_K}, then other "
                        "sizes when the cloud is refused; an explicit --k is used as given)")
    p.add_argument("--scale", default="auto",
                   help="per-coordinate scaling before distances: auto (default: columns in "
                        "different units, e.g. km and km/s, are brought to comparable spreads; "
                        "the choice is reported), none, standardize (unit variance per column) "
                        "or D comma-separated weights")
    p.add_argument("--triangulation", choices=["periodic", "patch"], default="periodic",
                   help="periodic Delaunay of the flat torus (default) or the paper's BFS patches")
    p.add_argument("--project", default="0,1,2",
                   help="the three coordinates written as x, y, z: names or indices "
                        "(e.g. x,vy,z) or pca (default: the first three)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the patch centres")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def _run_pipeline(points, columns, args):
    from ..pipeline import mesh_torus

    progress = _Progress(args.quiet)
    try:
        return mesh_torus(points, k=args.k, scale=_parse_scale(args.scale), columns=columns,
                          triangulation=args.triangulation, seed=args.seed, progress=progress)
    finally:
        progress.close()


def _report(mesh, inputs: dict, outputs: list[str]) -> dict:
    # per-sample arrays (e.g. Jacobi constant of every point) belong in data files, not here
    inputs = {k: v for k, v in inputs.items() if not (isinstance(v, (list, np.ndarray)) and len(v) > 64)}
    return {"torus_mesh_version": __import__("torus_core").__version__, "input": inputs,
            "outputs": outputs, "n_vertices": mesh.n_vertices, "n_faces": int(len(mesh.faces)),
            "dimension": mesh.dimension, "columns": mesh.columns,
            "toroidal_cycle_vertices": int(len(mesh.toroidal_cycle)),
            "poloidal_cycle_vertices": int(len(mesh.poloidal_cycle)),
            "diagnostics": mesh.diagnostics}


def _check_columns(columns, args, output):
    """What would fail only after the meshing, checked before it: at least 3 coordinates, the
    projection, PLY property names that stay distinct."""
    from ..io import ply_property_names
    from ..projection import parse_projection

    if len(columns) < 3:
        raise InputError(f"{args.input}: {len(columns)} coordinate column(s) "
                         f"({', '.join(columns)}); torus-mesh needs at least 3 coordinates")
    parse_projection(args.project, columns)
    if output.suffix.lower() == ".ply":
        ply_property_names(columns)


def cmd_mesh(args):
    from ..io import MESH_SUFFIXES, OutputSet, read_points, write_json, write_mesh

    out = Path(args.output)
    if out.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"{out}: output must end in .ply, .obj or .npz")
    with OutputSet([out, args.report], inputs=[args.input]):  # all checked before the work
        points, columns = read_points(args.input, delimiter=args.delimiter, header=args.header)
        _check_columns(columns, args, out)
        mesh = _run_pipeline(points, columns, args)
        write_mesh(out, mesh, projection=args.project, ascii=args.ascii, protect=[args.input])
        if args.report:
            write_json(args.report, _report(mesh, {"path": str(args.input)}, [str(out)]),
                       protect=[args.input])
    if not args.quiet:
        d = mesh.diagnostics
        print(f"{out}: {mesh.n_vertices} vertices, {len(mesh.faces)} faces, genus 1, "
              f"{sum(d['stage_seconds'].values()):.1f} s", file=sys.stderr)
    return 0


def cmd_check(args):
    from ..io import read_mesh
    from ..validation import validate

    mesh = read_mesh(args.mesh)
    report = validate(mesh.vertices, mesh.faces)
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
    else:
        print(report.summary())
    return 0 if report.is_torus else 1


def cmd_demo(args):
    from ..io import OutputSet, write_json, write_mesh

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file; --out names the folder to write the demo into")
    created = _make_folder(out)
    try:
        pictures = _demo_picture_paths(out, quiet=args.quiet)
        files = [out / "torus.ply", out / "torus.npz"] + pictures
        report_path = out / "report.json"
        with OutputSet(files + [report_path]):  # all checked before the work
            points, columns, meta = default_cloud(args.n)
            mesh = _run_pipeline(points, columns, args)
            write_mesh(files[0], mesh, projection=args.project)
            write_mesh(files[1], mesh)
            if pictures:
                _demo_pictures(mesh, out, args.project, meta.get("name", "built-in torus"))
            report = _report(mesh, meta, [str(f) for f in files] + [str(report_path)])
            write_json(report_path, report)
    except BaseException:
        for folder in created:  # leave no empty folder behind a failed demo
            try:
                folder.rmdir()
            except OSError:
                pass
        raise
    if not args.quiet:
        print(f"wrote {', '.join(str(f) for f in files)} and {report_path}", file=sys.stderr)
    return 0


def _make_folder(out: Path) -> list[Path]:
    """Create ``out`` and missing parents; returns the folders created, innermost first."""
    from ..errors import OutputError
    from ..io import os_error_message

    missing = [f for f in [out, *out.parents] if not f.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(os_error_message(e, out, "create the folder")) from None
    return missing


def default_cloud(n=None):
    """The built-in data of ``demo``: the datasets' default cloud when available, else a flat
    6D torus. Returns (points, columns, metadata)."""
    try:
        from ..datasets import default_cloud as dataset_default
    except ImportError:
        dataset_default = None
    if dataset_default is not None:
        return dataset_default() if n is None else dataset_default(n)
    from ..datasets import flat_torus

    n = 3000 if n is None else n
    pts, _, cols = flat_torus(n, dim=6, seed=0)
    return pts, cols, {"dataset": "flat_torus", "n": n, "dim": 6, "seed": 0}


def _demo_picture_paths(out: Path, quiet: bool) -> list[Path]:
    """The PNG figures and the HTML viewer the demo writes: none without matplotlib."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        if not quiet:
            print("torus-mesh: pictures skipped: matplotlib is not installed "
                  "(pip install 'torus-mesh[render]')", file=sys.stderr)
        return []
    return [out / "torus-mesh.png", out / "torus-cycles.png", out / "torus-viewer.html"]


def _demo_pictures(mesh, out, projection, dataset):
    """Write the files :func:`_demo_picture_paths` lists."""
    from .. import figures, viewer

    for style in ("mesh", "cycles"):
        figures.render_mesh_figure(mesh, out / f"torus-{style}.png", projection=projection,
                                   style=style, dataset=dataset, size=(1200, 900))
    viewer.write_viewer_html(mesh, out / "torus-viewer.html", dataset=dataset,
                             projection="0,1,2" if projection == "pca" else projection)


def register(sub):
    p = sub.add_parser("mesh", help=MESH_HELP, description=MESH_HELP)
    p.add_argument("input", help="point file: .csv .tsv .txt (header optional), .npy, .npz, .ply")
    p.add_argument("-o", "--output", required=True, help="mesh file to write: .ply, .obj or .npz")
    p.add_argument("--report", help="also write a JSON report (diagnostics, timings)")
    p.add_argument("--ascii", action="store_true", help="ASCII PLY instead of binary")
    p.add_argument("--delimiter", default=None, help="text delimiter (default: detect)")
    p.add_argument("--header", choices=["auto", "yes", "no"], default="auto",
                   help="whether the first text row names the columns (default: detect)")
    add_mesh_options(p)
    p.set_defaults(func=cmd_mesh)

    p = sub.add_parser("check", help="validate a mesh (.npz or .ply): closed, manifold, "
                                     "oriented, genus, folds; exit 1 unless it is a torus")
    p.add_argument("mesh")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("demo", help="run the main job on the built-in data and write "
                                    "DIR/torus.ply, DIR/torus.npz and DIR/report.json")
    p.add_argument("--out", required=True, help="output folder (created if missing)")
    p.add_argument("--n", type=int, default=None, help="number of points (default: dataset's)")
    add_mesh_options(p)
    p.set_defaults(func=cmd_demo)
