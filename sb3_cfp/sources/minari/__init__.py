"""Local Minari datasets (and gymnasium-robotics envs): facts, env and loader; nothing is ever downloaded.

- :mod:`~sb3_cfp.sources.minari.facts`: the ``minari:`` prefix, the data directory, local id resolution;
- :mod:`~sb3_cfp.sources.minari.env`: :func:`~sb3_cfp.sources.minari.env.make_minari_env` (the recorded env,
  flattened like the data);
- :mod:`~sb3_cfp.sources.minari.load`: :func:`~sb3_cfp.sources.minari.load.load_minari` and
  :func:`~sb3_cfp.sources.minari.load.write_minari_dataset`.
"""
