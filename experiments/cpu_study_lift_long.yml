# Fine-tuning from longer pretraining on Robomimic Lift (docs/results.md, "Fine-tuning after longer pretraining").
# The control grid (experiments/cpu_study_lift_control.yml) found the study's 10k-update actors under-trained: 30k
# (FQL) and 32k (FQL-CFP, critic-free) offline updates alone scored as high as or higher than 10k + 20k online. This
# grid starts online fine-tuning from exactly those pretrained actors: its offline settings equal the control's, so
# its pretraining keys are the control's, and with --pretrained-from the runner copies the control's pretrained
# models in and reuses them (without it, it pretrains them itself, about 15 minutes per run). Then FQL fine-tunes
# actor and critic for 10k online env steps; FQL-CFP creates a fresh critic, warms it up for 2k updates on the
# offline data and fine-tunes for 10k online env steps. 50 evaluation episodes after the offline phase (the same
# models and start states as the control's, hence the same scores), after the warm-up and after 10k online steps.
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_lift_long.yml --out results/cpu_study_lift_long \
#       --workers 2 --pretrained-from results/cpu_study_lift_control
#   python -m sb3_cfp.experiments report results/cpu_study_lift_long --out docs/results/lift_long
name: cpu_study_lift_long
algorithms: [fql, fql_cfp]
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
algorithm_overrides:
  fql: {offline_steps: 30000}
  fql_cfp: {offline_steps: 32000, warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 10000
checkpoint_every: 5000
