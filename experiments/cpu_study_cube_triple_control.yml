# Control of the Cube Triple CPU study (experiments/cpu_study_cube_triple.yml), built like the Cube Double control
# (experiments/cpu_study_cube_control.yml): the same settings, but every update of the study's runs spent on the
# offline data alone. FQL: 5k offline + 10k online updates -> 15k offline updates; FQL-CFP: 5k critic-free + 2k
# warm-up + 10k online updates -> 17k critic-free updates. The single online step after it is there only because a
# run needs one. If the study's final success is no higher than this, its rise came from training longer.
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_cube_triple_control.yml \
#       --out results/cpu_study_cube_triple_control --workers 2
#   python -m sb3_cfp.experiments report results/cpu_study_cube_triple_control --out docs/results/cube_triple_control
name: cpu_study_cube_triple_control
algorithms: [fql, fql_cfp]
envs: [cube-triple-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-triple-task1}
  env_kwargs: {max_episode_steps: 200}
  n_timesteps: 1
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  fql: {offline_steps: 15000}
  fql_cfp: {offline_steps: 17000, warmup_steps: 0}
evaluation:
  episodes: 50
  every: 5000
checkpoint_every: 5000
