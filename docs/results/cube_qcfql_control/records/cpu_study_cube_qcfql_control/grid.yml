name: cpu_study_cube_qcfql_control
algorithms:
- qcfql
- qcfql_cfp
envs:
- cube-double-play-singletask-task1-v0
seeds: 5
budget:
  width: 0.25
  depth: 2
overrides:
  dataset_kwargs:
    dataset_dir: data/ogbench_demos/cube-double-task1
  env_kwargs:
    max_episode_steps: 200
  n_timesteps: 1
  batch_size: 128
  alpha: 100
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  qcfql:
    offline_steps: 15000
  qcfql_cfp:
    offline_steps: 17000
    warmup_steps: 0
evaluation:
  episodes: 50
  every: 5000
checkpoint_every: 5000
