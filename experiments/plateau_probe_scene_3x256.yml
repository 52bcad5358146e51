# Second plateau probe on OGBench Scene task 1 from locally generated play data (docs/results.md, "The offline
# plateau"), at 3 x 256 networks and batch 256: the first probe (plateau_probe_scene.yml, 2 x 128, batch 128) stayed
# at 0-1/50 through 40k offline updates. Same question:
# how far does more offline training raise success, for O2O (actor + critic, FQL) and for CFP (behaviour cloning
# and its one-step policy only, FQL-CFP)? The offline phase runs 40k updates with an evaluation every 5k updates
# (evaluation.offline_every: the offline learning curve, pretrained/<key>/offline_curve.json). The runs then stop
# after one online step (and its one update): they exist only to record the curve's last point. Data: 200 play
# episodes of the scene domain made with the scripted oracle of the ogbench package (seed 0; synthetic, not the
# official 1,000-episode files). The paper's sparse reward for Scene, alpha 300, 3 x 256 networks, batch 256, the
# whole update compiled, 3 seeds.
#
#   python -m sb3_cfp.sources.ogbench generate --env scene --num-episodes 200 --seed 0 --workers 1 \
#       --out data/ogbench_play/scene
#   python -m sb3_cfp.experiments run experiments/plateau_probe_scene_3x256.yml \
#       --out results/plateau_probe_scene_3x256 --workers 1
#   python -m sb3_cfp.experiments plateau results/plateau_probe_scene_3x256 --out docs/results/plateau_probe_scene_3x256
name: plateau_probe_scene_3x256
algorithms: [fql, fql_cfp]
envs: [scene-play-singletask-task1-v0]
seeds: 3
budget:
  width: 0.5        # 512 -> 256
  depth: 3
overrides:
  dataset_kwargs: {dataset_dir: data/ogbench_play/scene, sparse: true}
  offline_steps: 40000
  n_timesteps: 1
  batch_size: 256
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
