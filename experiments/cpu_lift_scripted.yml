# A small CPU grid on Robomimic Lift with locally generated *scripted* demos (synthetic data in the MH layout, not
# robomimic MH: see docs/robomimic.md): FQL (O2O) and FQL-CFP with and without the warm-up Q-loss, two seeds,
# 3000 offline updates, 300 warm-up updates, 3000 online env steps, 256 x 2 networks, 5 evaluation episodes every
# 1000 online steps.
# The two FQL-CFP settings of a seed share one offline phase (6 runs, 4 offline phases). A pipeline demonstration;
# its numbers say nothing about the paper's claims.
#
#   python -m sb3_cfp.sources.robomimic --task lift --episodes 50 --out data/robomimic_scripted/lift_scripted.hdf5
#   python -m sb3_cfp.experiments run experiments/cpu_lift_scripted.yml --out results/cpu_lift_scripted
#   python -m sb3_cfp.experiments report results/cpu_lift_scripted --out results/cpu_lift_scripted/report
name: cpu_lift_scripted
algorithms: [fql, fql_cfp]
envs: [lift-mh-low_dim]
seeds: 2
budget:
  steps: 0.003      # 1M -> 3000 offline updates and online env steps
  width: 0.5        # 512 -> 256
  depth: 2
overrides:
  batch_size: 128
  dataset: data/robomimic_scripted/lift_scripted.hdf5
algorithm_overrides:
  fql_cfp: {warmup_q_loss: [true, false], warmup_steps: 300}
evaluation:
  episodes: 5
  every: 333334     # scaled with the steps: every 1000 online env steps
