# Fine-tuning from longer pretraining on Cube Double task 1 (docs/results.md). The control grid
# (experiments/cpu_study_cube_control.yml) found that 15k (FQL) and 17k (FQL-CFP, critic-free) offline updates alone
# score as high as the study's 5k offline + 10k online. This grid starts online fine-tuning from exactly those
# pretrained actors: its offline settings equal the control's, so its pretraining keys are the control's, and with
# --pretrained-from the runner copies the control's models in and reuses them (without it, it pretrains them
# itself). Then FQL fine-tunes actor and critic for 10k online env steps; FQL-CFP creates a fresh critic, warms it
# up for 2k updates on the offline data and fine-tunes for 10k online env steps. 50 evaluation episodes after the
# offline phase (the control's models and start states, hence its scores), after the warm-up and every 5k steps.
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_cube_long.yml --out results/cpu_study_cube_long \
#       --workers 2 --pretrained-from results/cpu_study_cube_control
#   python -m sb3_cfp.experiments report results/cpu_study_cube_long --out docs/results/cube_long
name: cpu_study_cube_long
algorithms: [fql, fql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  n_timesteps: 10000
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  fql: {offline_steps: 15000}
  fql_cfp: {offline_steps: 17000, warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 5000
checkpoint_every: 5000
