# The CPU-scale study's second OGBench task, Cube Triple task 1 (docs/results.md): the Cube Double study's settings
# (experiments/cpu_study_cube.yml) unchanged except the environment and its data. FQL (conventional O2O) against
# FQL-CFP, five seeds, from 100 locally generated task-directed demonstrations of task 1 (the ogbench wheel's
# scripted pick-and-place oracle aimed at the task's goal, noise 0.1: synthetic, not the official play data; see
# sb3_cfp.sources.ogbench.demos). 2 x 128 networks, batch 128, alpha 300, 5k offline updates, 2k warm-up updates
# (CFP), 10k online env steps at one update per step, 200-step episodes, 50 evaluation episodes after the offline
# phase, after the warm-up and every 5k online steps. One run takes about 10 minutes on one core.
#
#   python -m sb3_cfp.sources.ogbench demos --env cube-triple-play-singletask-task1-v0 --num-episodes 100 \
#       --noise 0.1 --seed 0 --out data/ogbench_demos/cube-triple-task1
#   python -m sb3_cfp.experiments run experiments/cpu_study_cube_triple.yml --out results/cpu_study_cube_triple \
#       --workers 2
#   python -m sb3_cfp.experiments report results/cpu_study_cube_triple --out docs/results/cube_triple
name: cpu_study_cube_triple
algorithms: [fql, fql_cfp]
envs: [cube-triple-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-triple-task1}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 5000
  n_timesteps: 10000
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  fql_cfp: {warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 5000
checkpoint_every: 5000
