# Warm-up Q-loss ablation of the plateau study (experiments/plateau_study_cube.yml): FQL-CFP's 2k-update warm-up
# with and without the actor's Q-loss (without: the actor keeps only its offline loss while the fresh critic
# calibrates; the paper's ablation), 5 seeds, 20k online steps evaluated every 2.5k. Naming warmup_q_loss gives these
# runs other pretraining keys than the study's (a key keeps the names of the post-offline settings a run sets), so
# this grid makes its own 50k-update models, the same offline phase as the study's; its "with" arm repeats the
# study's FQL-CFP arm within the grid.
#
#   python -m sb3_cfp.experiments run experiments/plateau_warmup_qloss_cube.yml \
#       --out results/plateau_warmup_qloss_cube --workers 2
#   python -m sb3_cfp.experiments report results/plateau_warmup_qloss_cube --out docs/results/plateau_warmup_qloss_cube
name: plateau_warmup_qloss_cube
algorithms: [fql_cfp]
envs: [cube-double-play-singletask-task1-v0]
seeds: 5
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_demos/cube-double-task1}
  env_kwargs: {max_episode_steps: 200}
  offline_steps: 50000
  n_timesteps: 20000
  batch_size: 128
  learning_starts: 0
  phase_log_interval: 5000
  compile_update: true
  warmup_q_loss: [true, false]
algorithm_overrides:
  fql_cfp: {alpha: 300, warmup_steps: 2000}
evaluation:
  episodes: 50
  every: 2500
  offline_every: 5000
checkpoint_every: 5000
