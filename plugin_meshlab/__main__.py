"""``python -m plugin_meshlab export-meshlab MESH -o out.ply``: the command without the
``torus-mesh`` entry point (same options, same one-line errors and exit status 2)."""
from __future__ import annotations

import sys

from torus_core.cli import ArgumentParser, run_command

from .cli import register


def _parser():
    parser = ArgumentParser(prog="python -m plugin_meshlab")
    register(parser.add_subparsers(dest="command", metavar="COMMAND", required=True))
    return parser


def main(argv=None) -> int:
    return run_command(_parser, argv)


if __name__ == "__main__":
    sys.exit(main())
