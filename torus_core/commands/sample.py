"""``torus-mesh sample``: states anywhere on a meshed torus, from its smooth or linear model."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError

SAMPLE_HELP = "states at chosen (u, v) or dynamical phases of a meshed torus (.npz or .ply)"


def _pairs(texts) -> np.ndarray:
    out = []
    for t in texts:
        try:
            a, b = (float(x) for x in t.replace(";", ",").split(","))
        except ValueError:
            raise InputError(f"--uv needs two comma-separated numbers, got {t!r}") from None
        out.append((a, b))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def _grid(text):
    try:
        return tuple(int(x) for x in text.lower().split("x", 1))
    except ValueError:
        raise InputError(f"--grid must look like 40x20, got {text!r}") from None


def cmd_sample(args):
    from ..io import read_mesh, write_points
    from ..mesh_model import sample_parameters, sample_states

    out = Path(args.output)
    if out.suffix.lower() not in (".csv", ".tsv", ".npz"):
        raise InputError(f"{out}: write .csv, .tsv or .npz")
    pairs = None
    if args.uv:
        # --uv takes (u, v) in turns, or with --phases (theta1, theta2) in rad
        pairs = _pairs(args.uv) / (2 * np.pi if args.phases else 1.0)
    turns = sample_parameters(pairs, _grid(args.grid) if args.grid else None, args.random,
                              args.seed)
    mesh = read_mesh(args.mesh)
    table, names = sample_states(mesh, turns, model=args.model, phases=args.phases)
    meta = {"mesh": str(args.mesh), "model": args.model, "phases": bool(args.phases),
            "n": int(len(table)),
            "surface_model": mesh.diagnostics.get("surface_model") if args.model == "smooth"
            else None}
    extra = {"metadata": np.array(json.dumps(meta, default=str))} \
        if out.suffix.lower() == ".npz" else None
    write_points(out, table, names, extra=extra, protect=[args.mesh])
    warning = (meta["surface_model"] or {}).get("warning")
    if warning:
        print(f"torus-mesh: warning: {warning}", file=sys.stderr)
    print(f"wrote {out} ({len(table)} states, {args.model} model; columns {', '.join(names)})",
          file=sys.stderr)
    return 0


def register(sub):
    p = sub.add_parser(
        "sample", help=SAMPLE_HELP,
        description=SAMPLE_HELP + ". The smooth model is the one stored by 'mesh --model' "
        "(fitted now when the file has none); linear is barycentric on the mesh triangles. "
        "With --phases the parameters are the dynamical phases (theta1, theta2) of a mesh made "
        "with --time-column: the flow moves them by (omega1 t, omega2 t).")
    p.add_argument("mesh", help="mesh file written by 'torus-mesh mesh' (.npz or .ply)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--uv", action="append", metavar="U,V",
                   help="a parameter pair (turns; with --phases: theta1,theta2 in rad); repeat")
    g.add_argument("--grid", metavar="NUxNV", help="a regular grid over [0, 1)^2 (or all phases)")
    g.add_argument("--random", type=int, metavar="N", help="N uniform random parameters")
    p.add_argument("--seed", type=int, default=0, help="seed of --random (default 0)")
    p.add_argument("--model", choices=["smooth", "linear"], default="smooth",
                   help="smooth Fourier model (default) or linear interpolation on the mesh")
    p.add_argument("--phases", action="store_true",
                   help="parameters are dynamical phases (needs a mesh with a time column)")
    p.add_argument("-o", "--output", required=True,
                   help="states file: .csv/.tsv (header row) or .npz (points, columns, metadata)")
    p.set_defaults(func=cmd_sample)
