# The paper's main comparison ("Critic-free Pretraining for Efficient Online Reinforcement Learning Fine-tuning",
# section "Main Result" and the appendix's task-level results table): the four flow algorithms in both paradigms,
# on the 28 tasks, five seeds, at the paper's budgets (1M offline updates, 1M online env steps, 512 x 4 networks, the
# task-specific alpha / N and the CFP warm-up steps of zoo_configs/). 1120 runs; GPU-scale: do not run it on a laptop.
#
#   python -m sb3_cfp.experiments run experiments/paper_main.yml --out results/paper_main --backend ray \
#       --ray-address auto
#
# Data: OGBench play datasets in $SB3_CFP_OGBENCH_DIR (or ~/.ogbench/data); Robomimic MH low_dim files; see
# docs/ogbench.md and docs/robomimic.md.
name: paper_main
algorithms: [qc, qc_cfp, fql, fql_cfp, qcfql_nstep, qcfql_nstep_cfp, qcfql, qcfql_cfp]
envs:
  - cube-double-play-singletask-task1-v0
  - cube-double-play-singletask-task2-v0
  - cube-double-play-singletask-task3-v0
  - cube-double-play-singletask-task4-v0
  - cube-double-play-singletask-task5-v0
  - cube-triple-play-singletask-task1-v0
  - cube-triple-play-singletask-task2-v0
  - cube-triple-play-singletask-task3-v0
  - cube-triple-play-singletask-task4-v0
  - cube-triple-play-singletask-task5-v0
  - cube-quadruple-play-singletask-task1-v0
  - cube-quadruple-play-singletask-task2-v0
  - cube-quadruple-play-singletask-task3-v0
  - cube-quadruple-play-singletask-task4-v0
  - cube-quadruple-play-singletask-task5-v0
  - puzzle-4x4-play-singletask-task1-v0
  - puzzle-4x4-play-singletask-task2-v0
  - puzzle-4x4-play-singletask-task3-v0
  - puzzle-4x4-play-singletask-task4-v0
  - puzzle-4x4-play-singletask-task5-v0
  - scene-play-singletask-task1-v0
  - scene-play-singletask-task2-v0
  - scene-play-singletask-task3-v0
  - scene-play-singletask-task4-v0
  - scene-play-singletask-task5-v0
  - lift-mh-low_dim
  - can-mh-low_dim
  - square-mh-low_dim
seeds: 5
evaluation:
  episodes: 50     # the references' protocol: 50 episodes every 100k online env steps
  every: 100000
