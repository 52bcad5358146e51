# Control of the Lift CPU study (experiments/cpu_study_lift.yml): the same settings, but every update of the study's
# runs spent on the offline data alone, with no online data. FQL: 10k offline + 20k online updates -> 30k offline
# updates; FQL-CFP: 10k critic-free + 2k warm-up + 20k online updates -> 32k critic-free updates. Its "after
# offline" success is the score of that much training without fine-tuning; the single online step that follows is
# there only because a run needs one. If the study's final success is no higher than this, its rise came from
# training longer, not from the online data.
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_lift_control.yml --out results/cpu_study_lift_control \
#       --workers 1
#   python -m sb3_cfp.experiments report results/cpu_study_lift_control --out docs/results/lift_control
name: cpu_study_lift_control
algorithms: [fql, fql_cfp]
envs: [lift-mh-low_dim]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset: data/robomimic_scripted/lift_scripted_50_seed0.hdf5
  n_timesteps: 1
  batch_size: 128
  alpha: 1000
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  fql: {offline_steps: 30000}
  fql_cfp: {offline_steps: 32000, warmup_steps: 0}
evaluation:
  episodes: 50
  every: 10000
checkpoint_every: 10000
