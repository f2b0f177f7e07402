"""``torus-mesh render`` (static pictures) and ``torus-mesh view`` (interactive HTML viewer)."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError

#: Largest picture side in pixels (matplotlib refuses pictures above 2^16 pixels a side).
MAX_PIXELS = 10000


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(s) for s in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size is WIDTHxHEIGHT in pixels, e.g. 1200x900, "
                                         f"not {text!r}") from None
    if not (0 < w <= MAX_PIXELS and 0 < h <= MAX_PIXELS):
        raise argparse.ArgumentTypeError(f"size {text!r}: width and height must be 1 to "
                                         f"{MAX_PIXELS} pixels")
    return w, h


def _add_common(p):
    p.add_argument("mesh", help="mesh file written by torus-mesh mesh (.npz keeps everything; "
                                ".ply works too)")
    p.add_argument("--project", default=None, metavar="A,B,C",
                   help="three coordinates to show, by name or index (x,vy,z) or pca (default: "
                        "the projection recorded in the mesh file by 'mesh --project', else the "
                        "first three)")
    p.add_argument("--view", default="-60,30", metavar="AZ,EL",
                   help="camera azimuth,elevation in degrees (default -60,30; write a negative "
                        "azimuth as --view=-60,30)")
    p.add_argument("--dataset", default=None, metavar="NAME",
                   help="dataset name for the default title (default: the mesh file's name)")
    p.add_argument("--title", default=None, help="the whole title, replacing the default one "
                                                 "(dataset name, N, D, projection, view)")


def register(subparsers):
    r = subparsers.add_parser(
        "render", help="draw the mesh (sidedness) or the graph cycles as PNG/SVG/PDF",
        description="Draw a torus mesh down-projected to 3D (needs matplotlib). Style 'mesh' "
                    "(paper Fig. 3): triangles coloured by the side seen from the view, blue "
                    "front and red back, thin light edges, points black. Style 'cycles' (paper "
                    "Fig. 2): kNN-graph edges orange, toroidal cycle green, poloidal cycle "
                    "blue, points black.")
    _add_common(r)
    r.add_argument("-o", "--output", default=None,
                   help="picture to write, .png/.svg/.pdf (default: MESH-STYLE.png beside MESH)")
    r.add_argument("--style", choices=("mesh", "cycles"), default="mesh",
                   help="mesh: sidedness of the triangles (default); cycles: the neighbour "
                        "graph and its two non-trivial cycles")
    r.add_argument("--size", type=_size, default=(1000, 750), metavar="WxH",
                   help="picture size in pixels (default 1000x750)")
    r.add_argument("--dpi", type=int, default=100, help="dots per inch (default 100)")
    r.add_argument("--aspect", choices=("auto", "equal", "cube"), default="auto",
                   help="axis scaling: 'equal' true shape, 'cube' each axis fills the box, "
                        "'auto' (default) true shape when the three spreads are within 10x of "
                        "each other (no axis shorter than 1/4 of the longest), else cube")
    r.add_argument("--edges", choices=("auto", "on", "off"), default="auto",
                   help="triangle edges (mesh style); auto fades them on small triangles and "
                        "leaves them out when the triangles come out only a few pixels wide")
    r.add_argument("--points", choices=("auto", "on", "off"), default="auto",
                   help="black input points (mesh style), same rule; their size follows "
                        "the mesh density")
    r.add_argument("--no-legend", action="store_true", help="leave out the colour key")
    r.set_defaults(func=run_render)

    v = subparsers.add_parser(
        "view", help="write a self-contained interactive HTML viewer",
        description="Write one HTML file (no network needed to open it) showing the mesh with "
                    "sidedness colours; drop-downs choose the coordinates on X, Y, Z and a "
                    "slider rotates the torus in the plane of any two coordinates.")
    _add_common(v)
    v.add_argument("-o", "--output", default=None,
                   help="HTML file to write (default: MESH.html beside MESH)")
    v.set_defaults(func=run_view)


def _read(path):
    from ..io import read_mesh

    return read_mesh(path)


def _dataset(args, mesh, src: Path) -> str:
    """Name for titles: --dataset, else what the mesh says it is, else the file name."""
    return str(args.dataset or mesh.diagnostics.get("dataset") or src.stem)


def run_render(args) -> int:
    from ..figures import check_picture_path, render_mesh_figure
    from ..io import OutputSet

    src = Path(args.mesh)
    out = Path(args.output) if args.output else src.with_name(f"{src.stem}-{args.style}.png")
    if not 0 < args.dpi <= 2400:
        raise InputError(f"--dpi must be 1 to 2400, got {args.dpi}")
    check_picture_path(out)
    with OutputSet([out], inputs=[src]):  # checked before the mesh is read
        mesh = _read(src)
        render_mesh_figure(mesh, out, projection=args.project or mesh.projection, view=args.view,
                           style=args.style,
                           title=args.title, dataset=_dataset(args, mesh, src), size=args.size,
                           dpi=args.dpi,
                           legend=not args.no_legend, aspect=args.aspect, edges=args.edges,
                           points=args.points, protect=(src,))
    print(f"wrote {out}")
    return 0


def run_view(args) -> int:
    from ..io import OutputSet
    from ..viewer import check_viewer_path, write_viewer_html

    src = Path(args.mesh)
    out = Path(args.output) if args.output else src.with_suffix(".html")
    check_viewer_path(out)
    with OutputSet([out], inputs=[src]):
        mesh = _read(src)
        projection = args.project or mesh.projection
        if args.project is None and projection == "pca":
            projection = "0,1,2"  # the viewer chooses coordinates, not principal axes
        write_viewer_html(mesh, out, projection=projection, view=args.view, title=args.title,
                          dataset=_dataset(args, mesh, src), protect=(src,))
    print(f"wrote {out}")
    return 0
