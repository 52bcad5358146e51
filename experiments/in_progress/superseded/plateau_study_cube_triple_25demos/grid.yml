name: plateau_study_cube_triple_25demos
algorithms:
- fql
- fql_cfp
envs:
- cube-triple-play-singletask-task1-v0
seeds: 5
budget:
  width: 0.25
  depth: 2
overrides:
  dataset_kwargs:
    dataset_dir: data/ogbench_demos/cube-triple-task1-25
  env_kwargs:
    max_episode_steps: 200
  offline_steps: 150000
  n_timesteps: 20000
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  fql_cfp:
    warmup_steps: 2000
evaluation:
  episodes: 50
  every: 2500
  offline_every: 10000
checkpoint_every: 10000
