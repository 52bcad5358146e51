#!/usr/bin/env bash
# Build the wheel and the sdist, install the wheel into a fresh virtual environment outside the checkout, and run a
# smoke test there: import, a tiny FQL_CFP learn() on generated OGBench data, and the RL Zoo CLI.
# Usage: bash scripts/wheel_smoke.sh   (needs the project's environment for `python -m build`: bash scripts/setup.sh)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
REPO="$PWD"
bash scripts/setup.sh
# shellcheck disable=SC1091
. "${VENV:-.venv}/bin/activate"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
python -m build --wheel --sdist --outdir "$WORK/dist" . >/dev/null
ls "$WORK/dist"
tar -tzf "$WORK"/dist/sb3_cfp-*.tar.gz > "$WORK/sdist.txt"
grep "zoo_configs/fql_cfp.yml" "$WORK/sdist.txt" >/dev/null || { echo "sdist lacks the zoo configs"; exit 1; }
python -m zipfile -l "$WORK"/dist/sb3_cfp-*.whl > "$WORK/wheel.txt"
grep "sb3_cfp/zoo_configs/fql_cfp.yml" "$WORK/wheel.txt" >/dev/null || { echo "wheel lacks the zoo configs"; exit 1; }
deactivate

python3 -m venv "$WORK/venv"
# shellcheck disable=SC1091
. "$WORK/venv/bin/activate"
python -m pip install --quiet --upgrade pip
bash "$REPO/scripts/install_torch.sh"   # the CPU build first (SB3_CFP_TORCH_INDEX chooses where from)
WHEEL="$(ls "$WORK"/dist/sb3_cfp-*.whl)"
python -m pip install --quiet -c "$REPO/constraints.txt" "${WHEEL}[ogbench,zoo]"

cd "$WORK"   # outside the checkout: only the installed package is importable
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
python - <<'PY'
import sb3_cfp
assert "site-packages" in sb3_cfp.__file__, sb3_cfp.__file__
from sb3_cfp import FQL_CFP
from sb3_cfp.sources.ogbench.generate import generate_play_dataset
generate_play_dataset("cube-double", out_dir="data", num_episodes=1, max_episode_steps=101, progress=False)
model = FQL_CFP(
    "MlpPolicy", "cube-double-play-singletask-task2-v0", dataset_kwargs={"dataset_dir": "data"},
    offline_steps=5, warmup_steps=3, batch_size=8, policy_kwargs=dict(net_arch=[16, 16]), seed=0,
)
model.learn(10)
assert model.phase == "online" and model.num_timesteps == 10
model.save("smoke.zip")
assert type(sb3_cfp.load("smoke.zip")) is FQL_CFP
print("wheel smoke: import, learn, save, load OK from", sb3_cfp.__file__)
PY
python -m sb3_cfp.train --help >/dev/null
SB3_CFP_OGBENCH_DIR="$WORK/data" python -m sb3_cfp.train --algo fql_cfp --env cube-double-play-singletask-v0 -n 30 \
  --eval-freq -1 -f "$WORK/logs" --num-threads 1 >/dev/null
test -f "$WORK/logs/fql_cfp/cube-double-play-singletask-v0_1/cube-double-play-singletask-v0.zip"
echo "wheel smoke: python -m sb3_cfp.train from the installed wheel OK"
