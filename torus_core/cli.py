"""The ``torus-mesh`` command line.

Sub-commands live in small modules (``torus_core.commands.*``), each exposing
``register(subparsers)`` that adds its parser and sets ``func``; other packages (e.g. the MeshLab
adapter) add theirs through the ``torus_mesh.commands`` entry-point group. Every error that
torus-mesh raises on purpose is printed as one line on stderr with exit status 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from importlib.metadata import entry_points

from .errors import TorusMeshError

COMMAND_MODULES = [
    "torus_core.commands.mesh",      # mesh, check, demo
    "torus_core.commands.generate",  # generate (datasets)
    "torus_core.commands.render",    # render, view (pictures)
    "torus_core.commands.sample", "torus_core.commands.frequencies",  # the torus as a model
]


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="torus-mesh",
        description="Mesh point clouds sampled from 2-tori in 3- to 6-dimensional space "
                    "(Basile, Tricoche, Lo, AAS 24-493).")
    parser.add_argument("--version", action="version", version=f"torus-mesh {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue  # that command is not part of this installation
            raise
        mod.register(sub)
    for ep in entry_points(group="torus_mesh.commands"):
        try:
            ep.load()(sub)
        except Exception as e:  # a broken add-on must not break the core commands
            print(f"torus-mesh: warning: command plugin {ep.name!r} failed to load: {e}",
                  file=sys.stderr)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except TorusMeshError as e:
        print(f"torus-mesh: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("torus-mesh: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
