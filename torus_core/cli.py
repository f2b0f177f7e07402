"""The ``torus-mesh`` command line.

Sub-commands live in small modules (``torus_core.commands.*``), each exposing
``register(subparsers)`` that adds its parser and sets ``func``; other packages (e.g. the MeshLab
adapter) add theirs through the ``torus_mesh.commands`` entry-point group.

The error promise (``docs/errors.md``): every error prints one line ``torus-mesh: error: ...`` on
stderr and exits with status 2, writes no output file and never changes an input; Ctrl-C exits
130 and SIGTERM 143, each with one line, leaving previous outputs as they were. Nothing heavy is
imported before the guard, so Ctrl-C during start-up is one line too.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import warnings

from .errors import InputError, Terminated, TorusMeshError

COMMAND_MODULES = [
    "torus_core.commands.mesh",      # mesh, check, demo
    "torus_core.commands.generate",  # generate (datasets)
    "torus_core.commands.render",    # render, view (pictures)
    "torus_core.commands.sample", "torus_core.commands.frequencies",  # the torus as a model
]

#: Set this environment variable to 1 to see the traceback of an unexpected error.
DEBUG_VARIABLE = "TORUS_MESH_DEBUG"


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the one-line error form: a usage error raises InputError (printed as
    ``torus-mesh: error: ...``, exit 2) instead of printing the usage block."""

    def error(self, message):
        raise InputError(f"{message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    import importlib
    from importlib.metadata import entry_points

    from . import __version__

    parser = ArgumentParser(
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


def one_line(text) -> str:
    """``text`` on one line (some library messages span several)."""
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def _raise_terminated(signum, frame):
    raise Terminated(signum)


@contextlib.contextmanager
def _sigterm_raises():
    """SIGTERM raises :class:`Terminated` in the main thread while the command runs, so the
    temporary files of unfinished outputs are removed as on Ctrl-C."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_command(make_parser, argv=None) -> int:
    """Build the parser (``make_parser()``), parse ``argv`` and run the chosen command under the
    error promise. Returns the exit status: the command's, 2 on any error, 130 on Ctrl-C, 143
    on SIGTERM."""
    try:
        # numpy's floating-point RuntimeWarnings are internal: the stages check their results
        # and raise a TorusMeshError that says what went wrong, in one line
        with _sigterm_raises(), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            parser = make_parser()
            args = parser.parse_args(argv)
            if not getattr(args, "func", None):
                raise InputError(f"choose a command (see '{parser.prog} --help')")
            return int(args.func(args) or 0)
    except TorusMeshError as e:
        print(f"torus-mesh: error: {one_line(e)}", file=sys.stderr)
        return 2
    except Terminated:
        print("torus-mesh: terminated (SIGTERM); unfinished outputs were removed", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("torus-mesh: interrupted (Ctrl-C); unfinished outputs were removed", file=sys.stderr)
        return 128 + signal.SIGINT
    except OSError as e:  # what the commands' own checks did not foresee
        from .io import os_error_message

        print(f"torus-mesh: error: {one_line(os_error_message(e, action='access'))}",
              file=sys.stderr)
        return 2
    except MemoryError:
        print("torus-mesh: error: out of memory; try fewer points or a smaller k", file=sys.stderr)
        return 2
    except Exception as e:
        if os.environ.get(DEBUG_VARIABLE) == "1":
            raise
        print(f"torus-mesh: error: internal error ({type(e).__name__}: {one_line(e)}); please "
              f"report it with the command line (set {DEBUG_VARIABLE}=1 for the traceback)",
              file=sys.stderr)
        return 2


def main(argv=None) -> int:
    return run_command(build_parser, argv)


def console_main() -> None:
    """The ``torus-mesh`` executable: :func:`main`, then exit with its status.

    After Ctrl-C or SIGTERM the outputs are already cleaned up, but worker threads of the
    meshing may still be computing; waiting for them takes seconds and finalizing the
    interpreter around them can crash, so the process then ends at once.
    """
    status = main()
    if status in (128 + signal.SIGINT, 128 + signal.SIGTERM) and threading.active_count() > 1:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":
    console_main()
