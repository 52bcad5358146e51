# Warm-up length ablation of the plateau study (experiments/plateau_study_cube.yml, whose CFP runs warm up for 2k
# updates): FQL-CFP with no warm-up and with 500 updates, the paper's ratio (10k warm-up updates after 1M offline
# ones: 1%, here of 50k), from the same 50k-update models (the warm-up is a post-offline setting: the pretraining keys
# are the study's, --pretrained-from), 5 seeds, 20k online steps evaluated every 2.5k.
#
#   python -m sb3_cfp.experiments run experiments/plateau_warmup_steps_cube.yml \
#       --out results/plateau_warmup_steps_cube --workers 2 --pretrained-from results/plateau_study_cube
#   python -m sb3_cfp.experiments report results/plateau_warmup_steps_cube --out docs/results/plateau_warmup_steps_cube
name: plateau_warmup_steps_cube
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
  warmup_steps: [0, 500]
algorithm_overrides:
  fql_cfp: {alpha: 300}
evaluation:
  episodes: 50
  every: 2500
  offline_every: 5000
checkpoint_every: 5000
