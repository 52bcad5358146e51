# The first grid to run: FQL (O2O) against FQL-CFP on Cube Double task 1, one seed, 1/2000 of the paper's steps
# (500 offline updates, 500 online env steps, 5 warm-up updates), 64 x 2 networks, 3 evaluation episodes of 200
# steps after each phase and every 250 online steps: two runs, one per core. It shows the whole
# pipeline (grid -> runs -> report); its numbers say nothing about the paper's claims.
#
#   python -m sb3_cfp.sources.ogbench demos --env cube-double-play-singletask-task1-v0 --num-episodes 20 --noise 0.1 --out data/tiny
#   python -m sb3_cfp.experiments run experiments/tiny.yml --out results/tiny
#   python -m sb3_cfp.experiments report results/tiny --out results/tiny/report
name: tiny
algorithms: [fql, fql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 1
budget:
  steps: 0.0005     # 1M -> 500 offline updates and online env steps; 10k -> 5 warm-up updates
  width: 0.125      # 512 -> 64
  depth: 2
overrides:
  batch_size: 64
  dataset_kwargs: {dataset_dir: data/tiny}
  env_kwargs: {max_episode_steps: 200}
evaluation:
  episodes: 3
  every: 500000     # scaled with the steps: every 250 online env steps
