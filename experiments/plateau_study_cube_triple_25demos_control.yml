# Equal-updates control of the Cube Triple study from the plateau on 25 demonstrations
# (experiments/plateau_study_cube_triple_25demos.yml): every update of a study run spent on the offline data alone,
# continued from the same 150k-update model (copied with --pretrained-from the study's results and continued).
# O2O: 150k + 20k -> 170k offline updates; CFP: 150k critic-free + 2k warm-up + 20k online -> 172k critic-free
# updates.
#
#   python -m sb3_cfp.experiments run experiments/plateau_study_cube_triple_25demos_control.yml \
#       --out results/plateau_study_cube_triple_25demos_control --workers 2 \
#       --pretrained-from results/plateau_study_cube_triple_25demos
#   python -m sb3_cfp.experiments report results/plateau_study_cube_triple_25demos_control \
#       --out docs/results/plateau_study_cube_triple_25demos_control
name: plateau_study_cube_triple_25demos_control
algorithms: [fql, fql_cfp]
envs: [cube-triple-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-triple-task1-25}
  env_kwargs: {max_episode_steps: 200}
  n_timesteps: 1
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  fql: {offline_steps: 170000}
  fql_cfp: {offline_steps: 172000, warmup_steps: 0}
evaluation:
  episodes: 50
  every: 10000
  offline_every: 10000
checkpoint_every: 10000
