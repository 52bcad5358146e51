# Equal-updates control of the longer-pretraining grid on Cube Double task 1 (experiments/cpu_study_cube_long.yml):
# the same settings, but every update of its runs spent on the offline data alone. FQL: 15k offline + 10k online
# updates -> 25k offline updates; FQL-CFP: 17k critic-free + 2k warm-up + 10k online updates -> 29k critic-free
# updates. The single online step after it is there only because a run needs one. If cpu_study_cube_long's final
# success is no higher than this grid's, its fine-tuning gain came from training longer, not from the online data.
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_cube_long_control.yml \
#       --out results/cpu_study_cube_long_control --workers 2
#   python -m sb3_cfp.experiments report results/cpu_study_cube_long_control --out docs/results/cube_long_control
name: cpu_study_cube_long_control
algorithms: [fql, fql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  n_timesteps: 1
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  fql: {offline_steps: 25000}
  fql_cfp: {offline_steps: 29000, warmup_steps: 0}
evaluation:
  episodes: 50
  every: 5000
checkpoint_every: 5000
