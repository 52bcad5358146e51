# The warm-up Q-loss ablation (section "Should we allow the fresh critic to guide actor?"): FQL-CFP, QCFQL-CFP and
# QCFQL-nstep-CFP with and without the actor's Q-loss during the warm-up (QC has no Q-loss, as the paper's footnote
# says), five seeds, the paper's warm-up steps per task. The paper names Cube Triple and Cube Double task 4 as the
# clearest cases but does not list its tasks; the ten Cube Double / Cube Triple tasks here are our choice.
# Both settings of a (algorithm, task, seed) reuse one pretrained checkpoint: 150 offline phases for 300 runs.
name: paper_warmup_qloss
algorithms: [fql_cfp, qcfql_cfp, qcfql_nstep_cfp]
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
  warmup_q_loss: [true, false]
evaluation:
  episodes: 50
  every: 100000
