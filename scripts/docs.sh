#!/usr/bin/env bash
# Build the HTML documentation into docs/_build/html, offline, with warnings as errors.
# Uses the project's virtual environment (scripts/setup.sh, which installs the docs extra) unless one is active.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
if [ -z "${VIRTUAL_ENV:-}" ]; then
  bash scripts/setup.sh
  # shellcheck disable=SC1091
  . "${VENV:-.venv}/bin/activate"
fi
if ! python -c "import sphinx, furo, myst_parser, sphinx_autodoc_typehints" 2>/dev/null; then
  python -m pip install --quiet -c constraints.txt -e ".[docs]"
fi
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
python -m sphinx -W --keep-going -b html docs docs/_build/html "$@"
