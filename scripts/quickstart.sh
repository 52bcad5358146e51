#!/usr/bin/env bash
# Set up the environment if needed, then run the default job (python -m sb3_cfp.quickstart --help for options).
# It installs only what the job uses: torch and the ogbench extra (with robomimic for --preset lift).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
extras="ogbench"
case " $* " in
  *" --preset lift "* | *" --preset=lift "* | *" robomimic-scripted "* | *"=robomimic-scripted "*) extras="ogbench,robomimic" ;;
esac
bash scripts/setup.sh "$extras"
# shellcheck disable=SC1091
. "${VENV:-.venv}/bin/activate"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
python -m sb3_cfp.quickstart "$@"
