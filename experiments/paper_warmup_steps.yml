# The warm-up steps ablation (section "Does the number of warm-up steps matter?" and its appendix figure):
# QCFQL-nstep-CFP and QCFQL-CFP with 0 to 100k warm-up steps, five seeds, paper budgets otherwise.
# The paper's text gives the range (0 to 0.1M) and "OGBench" but neither the grid points nor the tasks (they are
# only in its figures); the points and the ten Cube Double / Cube Triple tasks here are our choice.
# Every warm-up setting of a (algorithm, task, seed) reuses one pretrained checkpoint: 2 x 10 x 5 = 100 offline
# phases for 500 runs.
name: paper_warmup_steps
algorithms: [qcfql_nstep_cfp, qcfql_cfp]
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
seeds: 5
overrides:
  warmup_steps: [0, 5000, 10000, 50000, 100000]
evaluation:
  episodes: 50
  every: 100000
