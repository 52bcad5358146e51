# The warm-up ablation's "0" arm for experiments/cpu_study_lift_long.yml (docs/results.md): the same FQL-CFP runs
# (the control's 32k-update critic-free actors, 10k online env steps), but the fresh critic goes online with no
# warm-up at all. Paired by seed with that grid's FQL-CFP runs (2k warm-up updates):
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_lift_long_warmup0.yml \
#       --out results/cpu_study_lift_long_warmup0 --workers 2 --pretrained-from results/cpu_study_lift_long
#   python -m sb3_cfp.experiments report results/cpu_study_lift_long_warmup0 --out docs/results/lift_long_warmup0
#   python -m sb3_cfp.experiments compare results/cpu_study_lift_long_warmup0 results/cpu_study_lift_long \
#       --out docs/results/lift_long_warmup0/compare_with_2k_warmup.md
name: cpu_study_lift_long_warmup0
algorithms: [fql_cfp]
envs: [lift-mh-low_dim]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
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
