# Fifth plateau probe (docs/results.md, "The offline plateau"): a task whose plateau leaves room above it. On Cube
# Double task 1 from the 100 task-directed demonstrations (the fourth probe, experiments/plateau_probe_cube_150k.yml)
# the first run to finish, FQL seed 0, reached 47-50 of 50 at every evaluation from 90k updates on: a study from
# such a plateau has almost no room for fine-tuning to beat its control. Cube Triple task 1 from 100 task-directed demonstrations (the Cube Triple study's data
# and size: 2 x 128 networks, batch 128, alpha 300, 200-step episodes) rose more slowly in that study and its
# control. The offline phase runs 150k updates with an evaluation every 10k, for FQL (O2O: actor + critic) and
# FQL-CFP (behaviour cloning and the one-step policy only), the whole update compiled, 5 seeds (seed-major).
#
#   python -m sb3_cfp.sources.ogbench demos --env cube-triple-play-singletask-task1-v0 --num-episodes 100 \
#       --noise 0.1 --seed 0 --out data/ogbench_demos/cube-triple-task1
#   python -m sb3_cfp.experiments run experiments/plateau_probe_cube_triple.yml \
#       --out results/plateau_probe_cube_triple --workers 2
#   python -m sb3_cfp.experiments plateau results/plateau_probe_cube_triple --out docs/results/plateau_probe_cube_triple
name: plateau_probe_cube_triple
algorithms: [fql, fql_cfp]
envs: [cube-triple-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-triple-task1}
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
