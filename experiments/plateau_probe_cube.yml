# Third plateau probe (docs/results.md, "The offline plateau"): OGBench Cube Double task 1 from the 100 task-directed
# demonstrations every Cube Double study uses, at the studies' size (2 x 128 networks, batch 128), where those studies
# saw signal. They stopped offline at 5k-25k updates and their equal-updates controls were still rising. How far does
# more offline training raise success, for O2O (actor + critic: FQL, QCFQL) and for CFP (behaviour cloning and the
# one-step policy only: FQL-CFP, QCFQL-CFP)? The offline phase runs 50k updates with an evaluation every 5k
# (evaluation.offline_every: the offline learning curve, pretrained/<key>/offline_curve.json). The runs then stop
# after one online step: they exist only to record the curve's last point. The pretrained models are the starting
# points of the fine-tuning study (--pretrained-from). The studies' alphas (300 for FQL, 100 for QCFQL), the whole
# update compiled, 3 seeds.
#
#   python -m sb3_cfp.sources.ogbench demos --env cube-double-play-singletask-task1-v0 --num-episodes 100 \
#       --noise 0.1 --seed 0 --out data/ogbench_demos/cube-double-task1
#   python -m sb3_cfp.experiments run experiments/plateau_probe_cube.yml --out results/plateau_probe_cube --workers 2
#   python -m sb3_cfp.experiments plateau results/plateau_probe_cube --out docs/results/plateau_probe_cube
name: plateau_probe_cube
algorithms: [fql, fql_cfp, qcfql, qcfql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 3
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 50000
  n_timesteps: 1
  batch_size: 128
  learning_starts: 0
  phase_log_interval: 5000
  compile_update: true
algorithm_overrides:
  fql: {alpha: 300}
  fql_cfp: {alpha: 300, warmup_steps: 0}
  qcfql: {alpha: 100}
  qcfql_cfp: {alpha: 100, warmup_steps: 0}
evaluation:
  episodes: 50
  every: 5000
  offline_every: 5000
checkpoint_every: 5000
