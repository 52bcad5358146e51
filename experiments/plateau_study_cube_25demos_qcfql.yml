# The QCFQL half of the study from the plateau on 25 demonstrations (docs/results.md, "The offline plateau"): OGBench
# Cube Double task 1 from the sixth probe's 25 task-directed demonstrations, QCFQL (O2O) vs QCFQL-CFP, 5 seeds,
# 2 x 128 networks, batch 128, the studies' alpha 100 for QCFQL. The sixth probe has no QCFQL arm, so this grid trains
# the 150k offline phase itself, evaluated every 10k updates like the probe's (its offline curve is the plateau
# check: python -m sb3_cfp.experiments plateau), then a 2k-update warm-up for CFP and 20k online steps, evaluated
# every 2.5k steps. Its equal-updates control is experiments/plateau_study_cube_25demos_qcfql_control.yml. The
# whole update compiled.
#
#   python -m sb3_cfp.experiments run experiments/plateau_study_cube_25demos_qcfql.yml \
#       --out results/plateau_study_cube_25demos_qcfql --workers 2
#   python -m sb3_cfp.experiments plateau results/plateau_study_cube_25demos_qcfql \
#       --out docs/results/plateau_study_cube_25demos_qcfql/plateau
#   python -m sb3_cfp.experiments report results/plateau_study_cube_25demos_qcfql \
#       --out docs/results/plateau_study_cube_25demos_qcfql
name: plateau_study_cube_25demos_qcfql
algorithms: [qcfql, qcfql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1-25}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 150000
  n_timesteps: 20000
  batch_size: 128
  alpha: 100
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  qcfql_cfp: {warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 2500
  offline_every: 10000
checkpoint_every: 10000
