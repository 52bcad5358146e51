# QCFQL (action chunks of 5 steps, 5-step TD backups) against QCFQL-CFP on Cube Double task 1, five seeds, at the
# Cube Double study's settings (experiments/cpu_study_cube.yml: the same 100 task-directed demos, 2 x 128 networks,
# batch 128, 5k offline updates, 2k warm-up updates for CFP, 10k online env steps, 200-step episodes, 50 evaluation
# episodes after the offline phase, the warm-up and every 5k online steps) except alpha 100 and the horizon of 5,
# which are the paper's Cube Double values for QC-FQL (zoo_configs/qcfql.yml, qcfql_cfp.yml).
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_cube_qcfql.yml --out results/cpu_study_cube_qcfql \
#       --workers 2
#   python -m sb3_cfp.experiments report results/cpu_study_cube_qcfql --out docs/results/cube_qcfql
name: cpu_study_cube_qcfql
algorithms: [qcfql, qcfql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 5000
  n_timesteps: 10000
  batch_size: 128
  alpha: 100
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  qcfql_cfp: {warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 5000
checkpoint_every: 5000
