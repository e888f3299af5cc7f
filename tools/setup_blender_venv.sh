#!/usr/bin/env bash
# Create .venv-blender: Blender as a Python module (PyPI `bpy`) for the USD import check
# (tests/test_usd_blender.py, tools/blender_check.py, tools/blender_screenshot.py).
#
# Kept apart from .venv because the wheel is large (~350 MB download, ~1 GB installed).
# bpy 4.2 LTS wheels exist for CPython 3.11 only: PYTHON must be a 3.11 interpreter.
#
#   bash tools/setup_blender_venv.sh            # creates ./.venv-blender
#   BLENDER_VENV=/path PYTHON=python3.11 BPY_VERSION=4.2.0 bash tools/setup_blender_venv.sh
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3}"
VENV="${BLENDER_VENV:-.venv-blender}"
BPY_VERSION="${BPY_VERSION:-4.2.0}"

if [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "import bpy" >/dev/null 2>&1; then
  echo "$VENV: bpy already installed"
  exit 0
fi

ver="$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
if [ "$ver" != "3.11" ]; then
  echo "error: bpy $BPY_VERSION needs Python 3.11, $PYTHON is $ver" >&2
  exit 2
fi

"$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --upgrade pip
# numpy < 2: bpy 4.2 is built against the numpy 1.x ABI.
"$VENV/bin/python" -m pip install --quiet "bpy==$BPY_VERSION" "numpy<2"
"$VENV/bin/python" -c "import bpy; print('bpy', bpy.app.version_string)"
