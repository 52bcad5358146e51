#!/usr/bin/env bash
# Create (once) the project's virtual environment and install sb3-cfp from this checkout, pinned by constraints.txt:
# torch first, the CPU build (scripts/install_torch.sh; SB3_CFP_TORCH_INDEX chooses where it comes from), then the
# package in editable mode with the extras named by the first argument (default: every extra, which the tests and
# the docs build need). Safe to re-run: each extras set has its own stamp, redone when setup.cfg or constraints.txt
# changed. VENV=... picks another location, PYTHON=... another interpreter.
# Usage: bash scripts/setup.sh [EXTRAS]    e.g. bash scripts/setup.sh ogbench
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
VENV="${VENV:-.venv}"
PYTHON="${PYTHON:-python3}"
EXTRAS="${1:-ogbench,robomimic,minari,zoo,experiments,docs,dev}"
if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
# shellcheck disable=SC1091
. "$VENV/bin/activate"
stamp="$VENV/.sb3_cfp_installed-${EXTRAS//,/-}"
if [ ! -f "$stamp" ] || [ setup.cfg -nt "$stamp" ] || [ constraints.txt -nt "$stamp" ]; then
  python -m pip install --quiet --upgrade pip
  bash scripts/install_torch.sh
  python -m pip install --quiet -c constraints.txt -e ".[$EXTRAS]"
  touch "$stamp"
fi
