# The fine-tuning study from the offline plateau of the sixth probe (docs/results.md, "The offline plateau"): OGBench
# Cube Double task 1 from 25 task-directed demonstrations, FQL (O2O) vs FQL-CFP, 5 seeds, 2 x 128 networks, batch
# 128, alpha 300. From 100 demonstrations the offline curves reached 90-100% success and left fine-tuning nothing to
# beat its control by; from 25 they level off near a third of the episodes (the probe's plateau rule: FQL-CFP from
# 70k updates, FQL from 100k). Online fine-tuning starts from each paradigm's model after the probe's 150k offline
# updates (experiments/plateau_probe_cube_25demos.yml, whose pretrained models these are: --pretrained-from), with a
# 2k-update warm-up for CFP and 20k online steps, evaluated every 2.5k steps so that an early dip shows. Its
# equal-updates control is experiments/plateau_study_cube_25demos_control.yml. The whole update compiled.
#
#   python -m sb3_cfp.experiments run experiments/plateau_study_cube_25demos.yml \
#       --out results/plateau_study_cube_25demos --workers 2 --pretrained-from results/plateau_probe_cube_25demos
#   python -m sb3_cfp.experiments report results/plateau_study_cube_25demos --out docs/results/plateau_study_cube_25demos
name: plateau_study_cube_25demos
algorithms: [fql, fql_cfp]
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
  alpha: 300
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  fql_cfp: {warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 2500
  offline_every: 10000
checkpoint_every: 10000
