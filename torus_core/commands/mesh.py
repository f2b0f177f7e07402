"""``torus-mesh mesh``, ``torus-mesh check`` and ``torus-mesh demo``."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..errors import InputError
from . import default_k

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
    """Stage progress on stderr for ``progress(stage, fraction)`` of :func:`mesh_torus`.

    ``mode``: "bar" (a tqdm bar naming the running stage; the default on a terminal),
    "lines" (one line per finished stage with its seconds; ``--progress`` when stderr is not a
    terminal) or "off". The per-stage seconds of the whole run are printed by the caller from
    ``diagnostics["stage_seconds"]`` (a stage can run twice, e.g. the one-forms)."""

    def __init__(self, mode):
        self.mode = mode
        self.bar = None
        self.stage = None
        self.t_stage = time.perf_counter()
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=100, file=sys.stderr, leave=False,
                            bar_format="torus-mesh {desc:<16} {percentage:3.0f}%|{bar:24}| "
                                       "{elapsed}")

    def __call__(self, stage, fraction):
        now = time.perf_counter()
        if self.mode == "lines" and self.stage is not None:
            # one write with its newline: print() writes the newline separately, and a Ctrl-C
            # between the two glued the next line (the interruption's) onto this one
            sys.stderr.write(f"torus-mesh: {self.stage} took {now - self.t_stage:.1f} s\n")
        self.stage, self.t_stage = (None if stage == "done" else stage), now
        if self.bar is not None:
            self.bar.n = int(100 * fraction)
            self.bar.set_description_str(stage)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def progress_mode(args) -> str:
    """"bar" on a terminal, "lines" when asked with --progress elsewhere, else "off"."""
    if args.quiet:
        return "off"
    if sys.stderr.isatty():
        return "bar"
    return "lines" if args.progress else "off"


def stage_summary(mesh) -> str:
    """One closing line: total and per-stage seconds, e.g. ``6.2 s (graph 0.1, cycles 4.9, ...)``."""
    secs = mesh.diagnostics.get("stage_seconds", {})
    parts = ", ".join(f"{name} {t:.1f}" for name, t in secs.items())
    return f"{sum(secs.values()):.1f} s ({parts})"


def add_mesh_options(p):
    p.add_argument("--k", type=int, default=None,
                   help="neighbours per point in the kNN graph (default: {default_k}, then other "
                        "sizes when the cloud is refused; an explicit --k is used as given)")
    p.add_argument("--scale", default="auto",
                   help="per-coordinate scaling before distances: auto (default: columns in "
                        "different units, e.g. km and km/s, are brought to comparable spreads; "
                        "the choice is reported), none, standardize (unit variance per column) "
                        "or D comma-separated weights")
    p.add_argument("--triangulation", choices=["periodic", "patch"], default="periodic",
                   help="periodic Delaunay of the flat torus (default) or the paper's BFS patches")
    p.add_argument("--cycles", choices=["auto", "exact", "cells", "fast"], default="auto",
                   help="exact: the paper's minimum cycle basis of the whole graph; cells: the "
                        "span of its short cycles from the graph's triangles and hole cycles "
                        "where that is proven equal (else exact), same mesh; fast: the exact "
                        "method on a subsample, same mesh up to a change of (u, v) basis; auto "
                        "(default): cells up to {exact_max} points, fast above")
    p.add_argument("--project", default="0,1,2",
                   help="the three coordinates written as x, y, z and shown by default by "
                        "render, view and export-meshlab: names or indices (e.g. x,vy,z) or "
                        "pca (default: the first three)")
    p.add_argument("--seed", type=int, default=0,
                   help="random seed of the patch centres and the fast path's subsample")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--progress", action="store_true",
                   help="when stderr is not a terminal, print one line per finished stage "
                        "(on a terminal a progress bar is shown anyway)")


def _help_formatter():
    from . import deferred_help

    def exact_max():
        from ..pipeline import EXACT_MAX_POINTS

        return f"{EXACT_MAX_POINTS:,}"

    return deferred_help(default_k=default_k, exact_max=exact_max)


def _run_pipeline(points, columns, args):
    from ..pipeline import mesh_torus

    progress = _Progress(progress_mode(args))
    try:
        mesh = mesh_torus(points, k=args.k, scale=_parse_scale(args.scale), columns=columns,
                          triangulation=args.triangulation, cycles=args.cycles, seed=args.seed,
                          progress=progress)
    finally:
        progress.close()
    mesh.projection = args.project
    return mesh


def _report(mesh, inputs: dict, outputs: list[str]) -> dict:
    import numpy as np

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
    from ..mesh_model import attach_data, fit_models, split_columns

    with OutputSet([out, args.report], inputs=[args.input]):  # all checked before the work
        points, columns = read_points(args.input, delimiter=args.delimiter, header=args.header)
        split = split_columns(points, columns, args.columns, args.time_column)
        if split.time_column is not None and args.time_column is None and not args.quiet:
            print(f"torus-mesh: column {split.time_column!r} is taken as the time column (data, "
                  "not a coordinate); --time-column \"\" makes it a coordinate",
                  file=sys.stderr)
        _check_columns(split.columns, args, out)
        mesh = attach_data(_run_pipeline(split.geometry, split.columns, args), split)
        describe(mesh, input_metadata(args.input))
        if args.model:
            fit_models(mesh)
        write_mesh(out, mesh, ascii=args.ascii, protect=[args.input])
        if args.report:
            write_json(args.report, _report(mesh, {"path": str(args.input)}, [str(out)]),
                       protect=[args.input])
    if not args.quiet:
        print(f"torus-mesh: wrote {out}: {mesh.n_vertices} vertices, {len(mesh.faces)} faces, "
              f"genus 1 in {stage_summary(mesh)}", file=sys.stderr)
    return 0


def input_metadata(path) -> dict:
    """The metadata that ``torus-mesh generate`` wrote with a point file: ``OUT.json`` beside
    it, or the ``metadata`` entry of an NPZ; {} when there is none or it is unreadable (the
    points themselves were read already, so this never fails)."""
    p = Path(path)
    try:
        side = p.with_name(p.name + ".json")
        if side.is_file():
            return json.loads(side.read_text())
        if p.suffix.lower() == ".npz":
            import numpy as np

            with np.load(p, allow_pickle=False) as z:
                if "metadata" in z.files:
                    return json.loads(str(z["metadata"]))
    except (OSError, ValueError):
        pass
    return {}


def describe(mesh, meta: dict):
    """Copy the data set's name and units into ``mesh.diagnostics`` (saved in the NPZ), where
    titles and axis labels of the figures find them."""
    if isinstance(meta.get("name"), str):
        mesh.diagnostics.setdefault("dataset", meta["name"])
    if isinstance(meta.get("units"), dict):
        mesh.diagnostics["units"] = meta["units"]


def cmd_check(args):
    from ..io import read_mesh
    from dataclasses import replace

    from ..validation import as_judged_when_meshed, validate

    mesh = read_mesh(args.mesh)
    dihedral = validate(mesh.vertices, mesh.faces)
    report, note = as_judged_when_meshed(dihedral, mesh.diagnostics, mesh.vertices, mesh.faces)
    if args.json:
        d = report.as_dict()
        if note:
            d["dihedral_folded_edges"] = dihedral.folded_edges
        print(json.dumps(d, indent=2))
    else:
        lines = dihedral.summary().splitlines()
        if note:  # the dihedral count as found, then the judgement the mesh was made with
            lines[-1:] = [note, report.summary().splitlines()[-1]]
        elif dihedral.folded_edges and replace(dihedral, folded_edges=0).is_torus:
            lines.append("hint: a mesh of a coarse thin tube made by torus-mesh may bend by more "
                         "than the dihedral test allows; check its .npz, which records how its "
                         "folds were judged")
        print("\n".join(lines))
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
            describe(mesh, meta)
            write_mesh(files[0], mesh)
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
        print(f"torus-mesh: {mesh.n_vertices} vertices, {len(mesh.faces)} faces, genus 1 in "
              f"{stage_summary(mesh)}", file=sys.stderr)
        print(f"torus-mesh: wrote {', '.join(str(f) for f in files)} and {report_path}",
              file=sys.stderr)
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


CHECK_HELP = ("validate a triangle mesh: closed, manifold, consistently oriented, connected, "
              "genus 1, every vertex used, no degenerate or folded triangles; exit 0 for such a "
              "torus, 1 otherwise")
DEMO_HELP = ("mesh the built-in 6D CR3BP torus (Saturn-Enceladus L2 halo) and write DIR/torus.ply, "
             "DIR/torus.npz, DIR/report.json and, with matplotlib, DIR/torus-mesh.png, "
             "DIR/torus-cycles.png and the viewer DIR/torus-viewer.html")


def register(sub):
    fmt = _help_formatter()
    p = sub.add_parser("mesh", help=MESH_HELP, description=MESH_HELP + ". Progress goes to "
                       "stderr: a bar on a terminal, nothing elsewhere unless --progress.",
                       formatter_class=fmt)
    p.add_argument("input", help="point file: .csv .tsv .txt (header optional), .npy, .npz, .ply")
    p.add_argument("-o", "--output", required=True, help="mesh file to write: .ply, .obj or .npz")
    p.add_argument("--report", help="also write a JSON report (diagnostics, timings)")
    p.add_argument("--ascii", action="store_true", help="ASCII PLY instead of binary")
    p.add_argument("--delimiter", default=None, help="text delimiter (default: detect)")
    p.add_argument("--header", choices=["auto", "yes", "no"], default="auto",
                   help="whether the first text row names the columns (default: detect)")
    p.add_argument("--columns", metavar="A,B,...",
                   help="geometry columns (names or 0-based indices) that enter the graph; the "
                        "others travel with the points as data (default: all but the time column)")
    p.add_argument("--time-column", metavar="NAME",
                   help="column of sample times along one trajectory (data, never geometry): "
                        "enables 'torus-mesh frequencies' and dynamical phases (default: a "
                        "column named t or time, if any; \"\" for none)")
    p.add_argument("--model", action="store_true",
                   help="fit the smooth model of the torus (with --time-column: frequencies and "
                        "dynamical phases too) and store it with the mesh (see 'sample')")
    add_mesh_options(p)
    p.set_defaults(func=cmd_mesh)

    p = sub.add_parser("check", help=CHECK_HELP, description=CHECK_HELP + ".")
    p.add_argument("mesh", help="mesh file to check: .npz or .ply (written by torus-mesh or "
                                "any triangle PLY)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("demo", help=DEMO_HELP, description=DEMO_HELP + ".", formatter_class=fmt)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created if missing)")
    p.add_argument("--n", type=int, default=None,
                   help="number of points (default: the built-in cloud's, about 3,000)")
    add_mesh_options(p)
    p.set_defaults(func=cmd_demo)
