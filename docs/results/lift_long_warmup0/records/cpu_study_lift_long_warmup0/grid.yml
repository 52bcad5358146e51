name: cpu_study_lift_long_warmup0
algorithms:
- fql_cfp
envs:
- lift-mh-low_dim
seeds: 5
budget:
  width: 0.25
  depth: 2
overrides:
  dataset: data/robomimic_scripted/lift_scripted_50_seed0.hdf5
  n_timesteps: 10000
  batch_size: 128
  alpha: 1000
  learning_starts: 0
  phase_log_interval: 1000
  offline_steps: 32000
  warmup_steps: 0
evaluation:
  episodes: 50
  every: 10000
checkpoint_every: 5000
