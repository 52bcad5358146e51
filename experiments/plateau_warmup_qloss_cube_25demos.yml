# Warm-up Q-loss ablation of the study from the plateau on 25 demonstrations (docs/results.md, "The offline plateau";
# the paper's Q-loss ablation): FQL-CFP from the sixth probe's 150k-update models with the study's 2k-update warm-up,
# during which the actor keeps its offline objective (no Q-loss; the study's arm keeps it), 20k online steps evaluated
# every 2.5k, 5 seeds, the study's settings otherwise (experiments/plateau_study_cube_25demos.yml). One offline phase
# per seed, imported from the probe.
#
#   python -m sb3_cfp.experiments run experiments/plateau_warmup_qloss_cube_25demos.yml \
#       --out results/plateau_warmup_qloss_cube_25demos --workers 2 \
#       --pretrained-from results/plateau_probe_cube_25demos
#   python -m sb3_cfp.experiments report results/plateau_warmup_qloss_cube_25demos \
#       --out docs/results/plateau_cube_25demos_warmup_qloss
name: plateau_warmup_qloss_cube_25demos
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
  warmup_steps: 2000
  warmup_q_loss: false
evaluation:
  episodes: 50
  every: 2500
  offline_every: 10000
checkpoint_every: 10000
