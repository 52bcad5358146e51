# Control of the QCFQL Cube Double CPU study (experiments/cpu_study_cube_qcfql.yml): the same settings, but every
# update of the study's runs spent on the offline data alone. QCFQL: 5k offline + 10k online updates -> 15k offline
# updates; QCFQL-CFP: 5k critic-free + 2k warm-up + 10k online updates -> 17k critic-free updates. Its "after
# offline" success is the score of that much training without fine-tuning (the single online step after it is there
# only because a run needs one). If the study's final success is no higher, its rise came from training longer, not
# from the online data.
#
#   python -m sb3_cfp.experiments run experiments/cpu_study_cube_qcfql_control.yml \
#       --out results/cpu_study_cube_qcfql_control --workers 2
#   python -m sb3_cfp.experiments report results/cpu_study_cube_qcfql_control --out docs/results/cube_qcfql_control
#   python -m sb3_cfp.experiments compare results/cpu_study_cube_qcfql results/cpu_study_cube_qcfql_control \
#       --field-a online --field-b offline --out docs/results/cube_qcfql_control/compare_with_study.md
name: cpu_study_cube_qcfql_control
algorithms: [qcfql, qcfql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  n_timesteps: 1
  batch_size: 128
  alpha: 100
  learning_starts: 0
  phase_log_interval: 1000
algorithm_overrides:
  qcfql: {offline_steps: 15000}
  qcfql_cfp: {offline_steps: 17000, warmup_steps: 0}
evaluation:
  episodes: 50
  every: 5000
checkpoint_every: 5000
