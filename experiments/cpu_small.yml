# A small CPU grid that runs in minutes: FQL (O2O) against FQL-CFP on two Cube Double tasks, two seeds, 1/500 of the
# paper's steps (2000 offline updates, 2000 online env steps, 20 warm-up updates), 128 x 2 networks, 10 evaluation
# episodes every 500 online steps. It exercises the whole pipeline; its numbers say nothing about the paper's claims.
#
#   python -m sb3_cfp.sources.ogbench generate --env cube-double --num-episodes 40 --out data/ogbench-cpu-small
#   python -m sb3_cfp.experiments run experiments/cpu_small.yml --out results/cpu_small
#   python -m sb3_cfp.experiments report results/cpu_small --out results/cpu_small/report
name: cpu_small
algorithms: [fql, fql_cfp]
envs: [cube-double-play-singletask-task1-v0, cube-double-play-singletask-task2-v0]
seeds: 2
budget:
  steps: 0.002      # 1M -> 2000 offline updates and online env steps; 10k -> 20 warm-up updates
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  batch_size: 64
  dataset_kwargs: {dataset_dir: data/ogbench-cpu-small}
  env_kwargs: {max_episode_steps: 200}
evaluation:
  episodes: 10
  every: 250000     # scaled with the steps: every 500 online env steps
