# Sixth plateau probe (docs/results.md, "The offline plateau"): less data, for a plateau with room above it. From 100
# task-directed demonstrations the fourth and fifth probes' first runs (Cube Double and Cube Triple task 1, 150k
# offline updates) reached 88-100% success offline, which leaves fine-tuning almost nothing to beat its control by.
# Here the same Cube Double task 1 demonstrations, 25 instead of 100 (the generator's episode i does not depend on
# the number of episodes, so these are the first 25 of the 100), the fourth probe's size and settings otherwise:
# 2 x 128 networks, batch 128, alpha 300, 150k offline updates evaluated every 10k, the whole update compiled, 5
# seeds (seed-major), FQL-CFP (behaviour cloning and the one-step policy only) first, then FQL (O2O).
#
#   python -m sb3_cfp.sources.ogbench demos --env cube-double-play-singletask-task1-v0 --num-episodes 25 \
#       --noise 0.1 --seed 0 --out data/ogbench_demos/cube-double-task1-25
#   python -m sb3_cfp.experiments run experiments/plateau_probe_cube_25demos.yml \
#       --out results/plateau_probe_cube_25demos --workers 2
#   python -m sb3_cfp.experiments plateau results/plateau_probe_cube_25demos --out docs/results/plateau_probe_cube_25demos
name: plateau_probe_cube_25demos
algorithms: [fql_cfp, fql]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1-25}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 150000
  n_timesteps: 1
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  fql_cfp: {warmup_steps: 0}
evaluation:
  episodes: 50
  every: 10000
  offline_every: 10000
checkpoint_every: 10000
