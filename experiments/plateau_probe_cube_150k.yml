# Fourth plateau probe (docs/results.md, "The offline plateau"): the third probe's task, data and size (OGBench Cube
# Double task 1 from the 100 task-directed demonstrations, 2 x 128 networks, batch 128), trained three times as long.
# The third probe's 50k updates were not a plateau: continued to 70k-72k, its curves rose again. Here the offline
# phase runs 150k updates with an evaluation every 10k, so that the plateau rule (no significant rise after a point
# in the first two thirds of the budget) can see a plateau at up to 100k updates. The pretrained models, on the
# plateau if the rule finds one, are the starting points of the fine-tuning study from 150k updates
# (experiments/plateau_study_cube_150k.yml, --pretrained-from) and of its equal-updates control. FQL, FQL-CFP and
# QCFQL-CFP: QCFQL's critic-trained actor stayed at the floor (0-3 of 50) at every point to 70k updates, every seed,
# in the third probe and its continuation. The studies' alphas, the whole update compiled, 5 seeds (seed-major: a
# grid stopped part-way has every method at the same number of seeds).
#
#   python -m sb3_cfp.sources.ogbench demos --env cube-double-play-singletask-task1-v0 --num-episodes 100 \
#       --noise 0.1 --seed 0 --out data/ogbench_demos/cube-double-task1
#   python -m sb3_cfp.experiments run experiments/plateau_probe_cube_150k.yml --out results/plateau_probe_cube_150k \
#       --workers 2
#   python -m sb3_cfp.experiments plateau results/plateau_probe_cube_150k --out docs/results/plateau_probe_cube_150k
name: plateau_probe_cube_150k
algorithms: [fql, fql_cfp, qcfql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 150000
  n_timesteps: 1
  batch_size: 128
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
algorithm_overrides:
  fql: {alpha: 300}
  fql_cfp: {alpha: 300, warmup_steps: 0}
  qcfql_cfp: {alpha: 100, warmup_steps: 0}
evaluation:
  episodes: 50
  every: 10000
  offline_every: 10000
checkpoint_every: 10000
