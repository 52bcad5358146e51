# Warm-up length ablation of the study from the plateau on 25 demonstrations (docs/results.md, "The offline plateau";
# the paper's warm-up-steps ablation): FQL-CFP from the sixth probe's 150k-update models, 20k online steps evaluated
# every 2.5k, 5 seeds, the study's settings otherwise (experiments/plateau_study_cube_25demos.yml, whose 2k-update
# warm-up is the third length). No warm-up, and 850 updates, the paper's ratio (its 10k-update warm-up is 0.5% of its
# 2M updates; 0.5% of the 150k + 20k updates here). The Q-loss ablation is
# experiments/plateau_warmup_qloss_cube_25demos.yml. One offline phase per seed, imported from the probe.
#
#   python -m sb3_cfp.experiments run experiments/plateau_warmup_steps_cube_25demos.yml \
#       --out results/plateau_warmup_steps_cube_25demos --workers 2 \
#       --pretrained-from results/plateau_probe_cube_25demos
#   python -m sb3_cfp.experiments report results/plateau_warmup_steps_cube_25demos \
#       --out docs/results/plateau_cube_25demos_warmup_steps
name: plateau_warmup_steps_cube_25demos
algorithms: [fql_cfp]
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
  alpha: 300
  learning_starts: 0
  phase_log_interval: 10000
  compile_update: true
  warmup_steps: [0, 850]
evaluation:
  episodes: 50
  every: 2500
  offline_every: 10000
checkpoint_every: 10000
