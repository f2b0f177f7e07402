#!/usr/bin/env bash
# Run the Blender tests on one Blender release line, headless, in a venv of its own.
#
#   bash scripts/test_blender.sh SERIES [--install-only] [pytest args...]
#
# SERIES is 4.2, 4.5 or 5.0 (the pinned latest bpy of that line, below) or an exact bpy version
# such as 4.2.23. The venv .venv-bpy-<version> (Python 3.11, bpy, numpy < 2, torus-mesh editable,
# pytest) is created on first use and reused; pip's cache shares the downloads between runs.
# BLENDER_VENV=DIR uses another venv that already has that bpy (e.g. .venv, which has 5.0.1).
# Without pytest args it runs tests/test_blender_*.py.
set -euo pipefail
cd "$(dirname "$0")/.."
export PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONDONTWRITEBYTECODE=1

# Latest bpy on PyPI for each supported Blender line (`pip index versions bpy`, 2026-12).
declare -A LATEST=([4.2]=4.2.23 [4.5]=4.5.17 [5.0]=5.0.1)

series=${1:?usage: scripts/test_blender.sh 4.2|4.5|5.0|X.Y.Z [--install-only] [pytest args]}
shift
version=${LATEST[$series]:-$series}
if ! [[ $version =~ ^[0-9]+\.[0-9]+\.[0-9]+$ ]]; then
  echo "test_blender: '$series' is neither 4.2, 4.5, 5.0 nor a bpy version like 4.2.23" >&2
  exit 2
fi
install_only=0
if [ "${1:-}" = "--install-only" ]; then install_only=1; shift; fi

PY=${PYTHON:-python3.11}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
  echo "test_blender: bpy from PyPI needs Python 3.11; set PYTHON=/path/to/python3.11" >&2
  exit 2
fi
venv=${BLENDER_VENV:-.venv-bpy-$version}
if ! "$venv/bin/python" -c "import bpy, sys; sys.exit(bpy.app.version_string.split()[0] != '$version')" \
    2>/dev/null; then
  echo "== creating $venv (bpy $version)"
  [ -x "$venv/bin/python" ] || "$PY" -m venv "$venv"
  # bpy is built against numpy 1.x (Blender bundles numpy 1.26)
  "$venv/bin/python" -m pip install -q "bpy==$version" "numpy<2" pytest -e .
fi
"$venv/bin/python" -c "import bpy, numpy; print('bpy', bpy.app.version_string, 'numpy', numpy.__version__)"
[ "$install_only" = 1 ] && exit 0
if [ $# -eq 0 ]; then set -- -q tests/test_blender_*.py; fi
exec "$venv/bin/python" -m pytest "$@"
