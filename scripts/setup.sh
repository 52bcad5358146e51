#!/usr/bin/env bash
# Create (once) the project's virtual environment and install sb3-cfp with every extra, pinned by constraints.txt.
# Safe to re-run: it reinstalls only when setup.cfg or constraints.txt changed. VENV=... picks another location.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
VENV="${VENV:-.venv}"
PYTHON="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
# shellcheck disable=SC1091
. "$VENV/bin/activate"
stamp="$VENV/.sb3_cfp_installed"
if [ ! -f "$stamp" ] || [ setup.cfg -nt "$stamp" ] || [ constraints.txt -nt "$stamp" ]; then
  python -m pip install --quiet --upgrade pip
  # torch first, at the pinned CPU build; any other torch spec would pull several GB of CUDA wheels.
  python -m pip install --quiet torch==2.13.0
  python -m pip install --quiet -c constraints.txt -e ".[ogbench,robomimic,minari,zoo,experiments,docs,dev]"
  touch "$stamp"
fi
