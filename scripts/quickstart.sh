#!/usr/bin/env bash
# Set up the environment if needed, then run the default job (python -m sb3_cfp.quickstart --help for options).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
# shellcheck disable=SC1091
. "${VENV:-.venv}/bin/activate"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
python -m sb3_cfp.quickstart "$@"
