"""Robomimic low-dim tasks (Lift, Can, Square): facts, env, loader and scripted demos.

Scripted demos: ``python -m sb3_cfp.sources.robomimic --task lift --episodes 50 --out FILE.hdf5``.

- :mod:`~sb3_cfp.sources.robomimic.facts`: task names, env ids, time limits, observation keys, the data directory;
- :mod:`~sb3_cfp.sources.robomimic.env`: :class:`~sb3_cfp.sources.robomimic.env.RobomimicLowDimEnv` (robosuite,
  no ``robomimic`` package) and the gymnasium registration;
- :mod:`~sb3_cfp.sources.robomimic.load`: :func:`~sb3_cfp.sources.robomimic.load.load_robomimic` (MH/PH hdf5 layout);
- :mod:`~sb3_cfp.sources.robomimic.generate`: scripted Lift/Can demos in the MH layout (synthetic, never labelled MH).
"""
