# Plateau probe on OGBench Scene task 1 from locally generated play data (docs/results.md, "The offline plateau"):
# how far does more offline training raise success, for O2O (actor + critic, FQL) and for CFP (behaviour cloning
# and its one-step policy only, FQL-CFP)? The offline phase runs 40k updates with an evaluation every 5k updates
# (evaluation.offline_every: the offline learning curve, pretrained/<key>/offline_curve.json). The runs then stop
# after one online step (and its one update): they exist only to record the curve's last point. Data: 200 play
# episodes of the scene domain made with the scripted oracle of the ogbench package (seed 0; synthetic, not the
# official 1,000-episode files). The paper's sparse reward for Scene, alpha 300, 2 x 128 networks, batch 128, the
# whole update compiled, 3 seeds.
#
#   python -m sb3_cfp.sources.ogbench generate --env scene --num-episodes 200 --seed 0 --workers 1 \
#       --out data/ogbench_play/scene
#   python -m sb3_cfp.experiments run experiments/plateau_probe_scene.yml --out results/plateau_probe_scene --workers 1
#   python -m sb3_cfp.experiments report results/plateau_probe_scene --out docs/results/plateau_probe_scene
name: plateau_probe_scene
algorithms: [fql, fql_cfp]
envs: [scene-play-singletask-task1-v0]
seeds: 3
budget:
  width: 0.25       # 512 -> 128
  depth: 2
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_play/scene, sparse: true}
  offline_steps: 40000
  n_timesteps: 1
  batch_size: 128
  alpha: 300
  learning_starts: 0
  phase_log_interval: 5000
  compile_update: true
algorithm_overrides:
  fql_cfp: {warmup_steps: 0}
evaluation:
  episodes: 50
  every: 5000
  offline_every: 5000
checkpoint_every: 5000
