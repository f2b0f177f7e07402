#!/usr/bin/env bash
# Set up a virtual environment .venv with torus-mesh.   Usage: bash scripts/setup.sh [--test]
#   (no option)  what the main job needs: numpy, scipy, networkx, tqdm and matplotlib (the
#                pictures of `torus-mesh demo` / `render`); any Python 3.10 to 3.13
#   --test       also the Blender module bpy 5.0.1 (needs Python 3.11), pymeshlab, pypardiso and
#                the test tools; as root, Debian's chromium and chromium-driver for the
#                viewer's browser test
# The interpreter is $PYTHON if set, else python3.11 with --test, else python3.
set -euo pipefail
cd "$(dirname "$0")/.."
export PIP_DISABLE_PIP_VERSION_CHECK=1
test_tools=0
case "${1:-}" in
  "") ;;
  --test) test_tools=1 ;;
  *) echo "setup: unknown option ${1}; usage: bash scripts/setup.sh [--test]" >&2; exit 2 ;;
esac

if [ -n "${PYTHON:-}" ]; then PY=$PYTHON
elif [ "$test_tools" = 1 ] && command -v python3.11 >/dev/null && python3.11 -c '' 2>/dev/null
then PY=python3.11
else PY=python3
fi
"$PY" -c 'import sys; sys.exit(not (3, 10) <= sys.version_info[:2] <= (3, 13))' || {
  echo "setup: torus-mesh needs Python 3.10 to 3.13; $PY is $("$PY" --version 2>&1)" >&2; exit 1; }
if [ "$test_tools" = 1 ] && ! "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "setup: --test installs bpy 5.0.1 (the Blender tests), which needs Python 3.11;" \
       "$PY is $("$PY" --version 2>&1); set PYTHON=python3.11" >&2
  exit 1
fi

version='import sys; print("%d.%d" % sys.version_info[:2])'
if [ -x .venv/bin/python ] && [ "$(.venv/bin/python -c "$version")" != "$("$PY" -c "$version")" ]; then
  echo "setup: .venv has Python $(.venv/bin/python -c "$version"), not $("$PY" -c "$version");" \
       "remove it (rm -r .venv) and run this again" >&2
  exit 1
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv

extras="render"
# command 1 skips compiling every installed module up front (scipy and matplotlib have thousands;
# Python compiles the few it imports when they are first used): about 40 % of the set-up time
compile="--no-compile"
if [ "$test_tools" = 1 ]; then
  extras="all,test"
  compile=""
  if [ "$(id -u)" = 0 ] && ! command -v chromium >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq && apt-get install -y -qq chromium chromium-driver >/dev/null
  fi
fi
.venv/bin/python -m pip install -q $compile -e ".[${extras}]"
echo "setup: .venv ready ($(.venv/bin/python -c 'import sys, numpy, scipy; print("Python %d.%d," % sys.version_info[:2], "numpy", numpy.__version__, "scipy", scipy.__version__)'))"
