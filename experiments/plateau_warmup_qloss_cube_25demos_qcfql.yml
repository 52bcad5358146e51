# Warm-up Q-loss ablation of the QCFQL half of the study from the plateau on 25 demonstrations
# (experiments/plateau_study_cube_25demos_qcfql.yml): QCFQL-CFP from that grid's 150k-update models, with the actor
# kept on its offline objective (behaviour cloning and distillation, no Q-term) during the 2k-update warm-up of its
# fresh critic, the study's settings otherwise. Why: in every QCFQL-CFP run so far the warm-up with the Q-loss took
# success below the pretrained actor's (the study's seeds 0 and 1: 40 -> 10 and 38 -> 30 of 50; the 5k-update Cube
# Double study: 1-8 -> 0-2 of 50), while for FQL-CFP the Q-loss made no difference
# (experiments/plateau_warmup_qloss_cube_25demos.yml). One offline phase per seed, imported from the study.
#
#   python -m sb3_cfp.experiments run experiments/plateau_warmup_qloss_cube_25demos_qcfql.yml \
#       --out results/plateau_warmup_qloss_cube_25demos_qcfql --workers 2 \
#       --pretrained-from results/plateau_study_cube_25demos_qcfql
#   python -m sb3_cfp.experiments report results/plateau_warmup_qloss_cube_25demos_qcfql \
#       --out docs/results/plateau_cube_25demos_qcfql_warmup_qloss
name: plateau_warmup_qloss_cube_25demos_qcfql
algorithms: [qcfql_cfp]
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
  alpha: 100
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
  warmup_steps: 2000
  warmup_q_loss: false
evaluation:
  episodes: 50
  every: 2500
  offline_every: 10000
checkpoint_every: 10000
