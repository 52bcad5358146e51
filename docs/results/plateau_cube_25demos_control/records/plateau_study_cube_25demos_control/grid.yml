name: plateau_study_cube_25demos_control
algorithms:
- fql
- fql_cfp
envs:
- cube-double-play-singletask-task1-v0
seeds: 5
budget:
  width: 0.25
  depth: 2
overrides:
  dataset_kwargs:
    dataset_dir: data/ogbench_demos/cube-double-task1-25
  env_kwargs:
    max_episode_steps: 200
  n_timesteps: 1
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  fql:
    offline_steps: 170000
  fql_cfp:
    offline_steps: 172000
    warmup_steps: 0
evaluation:
  episodes: 50
  every: 10000
  offline_every: 10000
checkpoint_every: 10000
