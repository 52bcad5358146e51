"""OGBench manipulation domains: facts, env factory, loader and generator (``python -m sb3_cfp.sources.ogbench``).

- :mod:`~sb3_cfp.sources.ogbench.facts`: ids, domains, tasks, sparse rules, the data directory (no simulator import);
- :mod:`~sb3_cfp.sources.ogbench.env`: :func:`~sb3_cfp.sources.ogbench.env.make_ogbench_env` and the gymnasium
  registration;
- :mod:`~sb3_cfp.sources.ogbench.load`: :func:`~sb3_cfp.sources.ogbench.load.load_ogbench` (official or generated
  files -> :class:`~sb3_cfp.datasets.OfflineDataset`);
- :mod:`~sb3_cfp.sources.ogbench.generate`: the seeded 'play' data generator and the command line;
- :mod:`~sb3_cfp.sources.ogbench.episodes`: what both generators share (split sizes, episode seeds, file dtypes,
  the atomic ``.npz`` writer);
- :mod:`~sb3_cfp.sources.ogbench.demos`: task-directed cube demonstrations (a noisy scripted oracle aimed at one
  singletask's goal; synthetic data for CPU-scale experiments).
"""
