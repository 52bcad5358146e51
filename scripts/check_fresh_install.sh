#!/usr/bin/env bash
# Acceptance test of the install: in a private mount namespace where libEGL cannot be loaded (each libEGL file of
# the linker cache hidden under an empty bind mount), with no display and no MUJOCO_GL, clone this repository's
# HEAD into a temporary directory, and run the README's quickstart command there (`bash scripts/quickstart.sh`,
# which makes a fresh virtual environment) at a tiny budget. It fails if libEGL still loads, if the job fails, if
# the job's output shows a warning, or if the job's files are missing.
# Usage: bash scripts/check_fresh_install.sh [QUICKSTART ARGS...]   (default: the tiny budget below; Linux, needs
# `unshare`, as root or with user namespaces; about 3-5 minutes on 2 cores, most of it the install)
# SB3_CFP_TORCH_INDEX is passed through (scripts/install_torch.sh). KEEP=1 keeps the temporary directory.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TINY=(--num-episodes 4 --offline-steps 50 --warmup-steps 20 -n 400 --eval-freq 200 --eval-episodes 2
  --batch-size 16 --net-arch 16 16)

if [ "${SB3_CFP_IN_NAMESPACE:-}" != "1" ]; then
  flags=(--mount --propagation private)
  [ "$(id -u)" = "0" ] || flags+=(--map-root-user)
  exec unshare "${flags[@]}" env SB3_CFP_IN_NAMESPACE=1 bash "${BASH_SOURCE[0]}" "$@"
fi

# Hide libEGL: an empty file over each one, so that dlopen fails as on a machine without the library.
mapfile -t libs < <(ldconfig -p | awk '/libEGL/ {print $NF}' | xargs -r -n1 readlink -f | sort -u)
for lib in "${libs[@]}"; do
  mount --bind /dev/null "$lib"
done
if python3 -c "import ctypes; ctypes.CDLL('libEGL.so.1')" 2>/dev/null; then
  echo "check_fresh_install.sh: libEGL still loads; cannot test an install without it" >&2
  exit 1
fi
echo "check_fresh_install.sh: libEGL hidden (${#libs[@]} files); cloning $(git -C "$REPO" rev-parse --short HEAD)"

WORK="$(mktemp -d)"
[ "${KEEP:-}" = "1" ] || trap 'rm -rf "$WORK"' EXIT
git clone --quiet "$REPO" "$WORK/sb3-cfp"
cd "$WORK/sb3-cfp"
args=("$@")
[ ${#args[@]} -gt 0 ] || args=("${TINY[@]}")
log="$WORK/quickstart.log"
start=$SECONDS
env -u MUJOCO_GL -u DISPLAY -u WAYLAND_DISPLAY -u VIRTUAL_ENV -u PYTHONPATH \
  bash scripts/quickstart.sh "${args[@]}" 2>&1 | tee "$log"
echo "check_fresh_install.sh: install and job took $((SECONDS - start)) s"

# The job's own output starts at its first [data] line; before it is pip's, which reports on the machine's setup.
job="$(sed -n '/^\[data\]/,$p' "$log")"
if [ -z "$job" ]; then
  echo "check_fresh_install.sh: the job printed nothing" >&2
  exit 1
fi
if grep -n -i -E "warn|error" <<<"$job"; then
  echo "check_fresh_install.sh: the job's output has the warnings above" >&2
  exit 1
fi
for file in summary.json learning_curve.png fql_cfp/model.zip fql_cfp/control.json; do
  test -s "results/quickstart/$file" || { echo "check_fresh_install.sh: no results/quickstart/$file" >&2; exit 1; }
done
echo "check_fresh_install.sh: OK (fresh clone, fresh .venv, no libEGL, no MUJOCO_GL, no warnings)"
