name: plateau_probe_scene_3x256
algorithms:
- fql
- fql_cfp
envs:
- scene-play-singletask-task1-v0
seeds: 3
budget:
  width: 0.5
  depth: 3
overrides:
  dataset_kwargs:
    dataset_dir: data/ogbench_play/scene
    sparse: true
  offline_steps: 40000
  n_timesteps: 1
  batch_size: 256
  alpha: 300
  learning_starts: 0
  phase_log_interval: 5000
  compile_update: true
algorithm_overrides:
  fql_cfp:
    warmup_steps: 0
evaluation:
  episodes: 50
  every: 5000
  offline_every: 5000
checkpoint_every: 5000
