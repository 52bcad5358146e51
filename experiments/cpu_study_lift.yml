# The CPU-scale study on Robomimic Lift (docs/results.md): FQL (conventional O2O) against FQL-CFP, five seeds, at
# the settings the probes found (docs/results.md, "Probes"): 2 x 128 networks, batch 128, alpha 1000, 10k offline
# updates, 2k warm-up updates (CFP), 20k online env steps at one update per step, 50 evaluation episodes after the
# offline phase, after the warm-up and every 10k online steps.
# The data are 49 locally generated *scripted* demos in the MH layout (synthetic, not robomimic MH: see
# docs/robomimic.md). One run takes about 15 minutes on one core.
#
#   python -m sb3_cfp.sources.robomimic --task lift --episodes 50 --seed 0 \
#       --out data/robomimic_scripted/lift_scripted_50_seed0.hdf5
#   python -m sb3_cfp.experiments run experiments/cpu_study_lift.yml --out results/cpu_study_lift --workers 1
#   python -m sb3_cfp.experiments report results/cpu_study_lift --out docs/results/lift
name: cpu_study_lift
algorithms: [fql, fql_cfp]
envs: [lift-mh-low_dim]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset: data/robomimic_scripted/lift_scripted_50_seed0.hdf5
  offline_steps: 10000
  n_timesteps: 20000
  batch_size: 128
  alpha: 1000
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  fql_cfp: {warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 10000
checkpoint_every: 5000
