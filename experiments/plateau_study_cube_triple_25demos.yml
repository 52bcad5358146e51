# The second task of the study from the offline plateau (docs/results.md, "The offline plateau"): OGBench Cube Triple
# task 1 from 25 task-directed demonstrations (the first 25 of the fifth probe's 100: the generator's episode i does
# not depend on the number of episodes), FQL (O2O) vs FQL-CFP, 5 seeds, the sixth probe's size and settings: 2 x 128
# networks, batch 128, alpha 300, 200-step episodes. From 100 demonstrations the fifth probe's first seed reached
# 46-47 of 50 at 150k offline updates; from 25 the Cube Double curves levelled off near a third. This grid is probe
# and study in one: it trains the 150k offline phase itself, evaluated every 10k updates (its offline curve is the
# plateau check: python -m sb3_cfp.experiments plateau), then a 2k-update warm-up for CFP and 20k online steps,
# evaluated every 2.5k steps so that an early dip shows. Its equal-updates control is
# experiments/plateau_study_cube_triple_25demos_control.yml. The whole update compiled. Cube Triple's task 1 is a
# single pick-and-place, like Cube Double's, with a third cube on the table and other positions.
#
#   python -m sb3_cfp.sources.ogbench demos --env cube-triple-play-singletask-task1-v0 --num-episodes 25 \
#       --noise 0.1 --seed 0 --out data/ogbench_demos/cube-triple-task1-25
#   python -m sb3_cfp.experiments run experiments/plateau_study_cube_triple_25demos.yml \
#       --out results/plateau_study_cube_triple_25demos --workers 2
#   python -m sb3_cfp.experiments plateau results/plateau_study_cube_triple_25demos \
#       --out docs/results/plateau_study_cube_triple_25demos/plateau
#   python -m sb3_cfp.experiments report results/plateau_study_cube_triple_25demos \
#       --out docs/results/plateau_study_cube_triple_25demos
name: plateau_study_cube_triple_25demos
algorithms: [fql, fql_cfp]
envs: [cube-triple-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-triple-task1-25}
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
