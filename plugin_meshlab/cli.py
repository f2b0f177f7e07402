"""``torus-mesh export-meshlab MESH -o out.ply``: a mesh for the MeshLab GUI (no pymeshlab needed).

Registered through the entry point group ``torus_mesh.commands``::

    [project.entry-points."torus_mesh.commands"]
    export-meshlab = "plugin_meshlab.cli:register"
"""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``export-meshlab`` sub-command to an argparse sub-parser collection."""
    p = subparsers.add_parser(
        "export-meshlab",
        help="write a PLY + .mlx filter scripts for the MeshLab GUI",
        description="Write MESH (a torus-mesh .npz or .ply) as a PLY that MeshLab opens with up "
                    "to 7 coordinates in the channels x, y, z, nx, ny, nz, quality (in column "
                    "order), plus .mlx scripts (Filters > Load/Apply Script) that turn them "
                    "into named attributes and show any three coordinates.")
    p.add_argument("mesh", metavar="MESH", help="mesh written by 'torus-mesh mesh' (.npz or .ply)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.ply",
                   help="PLY to write; the first script goes to OUT.mlx")
    p.add_argument("-p", "--project", action="append", metavar="SPEC",
                   help="a projection to write a script for: three column names or indices "
                        "(x,vy,z) or 'pca'; repeat for more (OUT.<a>_<b>_<c>.mlx). "
                        "Default: the projection recorded in MESH by 'mesh --project', else "
                        "the first three columns")
    p.add_argument("--columns", metavar="LIST",
                   help="comma-separated columns to export (default all; at most 7)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from torus_core.io import read_mesh

    from .export import export_meshlab

    mesh = read_mesh(args.mesh)
    result = export_meshlab(mesh, Path(args.output), projections=args.project or [mesh.projection],
                            columns=args.columns, protect=[args.mesh])
    print(f"wrote {result.ply}: {mesh.n_vertices} vertices, {len(mesh.faces)} faces")
    for column, channel in result.channels.items():
        attr = result.attributes[column]
        note = f" (attribute {attr})" if attr != column else ""
        print(f"  channel {channel:<8} = {column}{note}")
    for labels, path in result.scripts:
        print(f"wrote {path}: projection {', '.join(labels)}")
    return 0
