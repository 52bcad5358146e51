# The fine-tuning study from 150k offline updates (docs/results.md, "The offline plateau"): OGBench Cube Double task 1
# from the 100 task-directed demonstrations, FQL vs FQL-CFP and QCFQL vs QCFQL-CFP, 5 seeds, 2 x 128 networks, batch
# 128. The 50k-update study (experiments/plateau_study_cube.yml) started below the plateau: its models went on rising
# offline. Here online fine-tuning starts from each paradigm's model after the 150k offline updates of the fourth
# plateau probe (experiments/plateau_probe_cube_150k.yml, whose runs' pretrained models these are; --pretrained-from),
# with a 2k-update warm-up for CFP and 20k online steps, evaluated every 2.5k steps so that an early dip shows. The
# probe has no QCFQL (O2O) arm: its 150k offline phase, with the same evaluation every 10k updates, is trained here.
# Its equal-updates control is experiments/plateau_study_cube_150k_control.yml. The studies' alphas (300 for FQL,
# 100 for QCFQL), the whole update compiled.
#
#   python -m sb3_cfp.experiments run experiments/plateau_study_cube_150k.yml --out results/plateau_study_cube_150k \
#       --workers 2 --pretrained-from results/plateau_probe_cube_150k
#   python -m sb3_cfp.experiments report results/plateau_study_cube_150k --out docs/results/plateau_study_cube_150k
name: plateau_study_cube_150k
algorithms: [fql, fql_cfp, qcfql, qcfql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 150000
  n_timesteps: 20000
  batch_size: 128
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  fql: {alpha: 300}
  fql_cfp: {alpha: 300, warmup_steps: 2000}
  qcfql: {alpha: 100}
  qcfql_cfp: {alpha: 100, warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 2500
  offline_every: 10000
checkpoint_every: 10000
