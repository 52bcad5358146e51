"""Environment factories and wrappers, registered with gymnasium on import.

Importing :mod:`sb3_cfp` (or this package) registers every env id the project supports, so an id string is
enough for ``gymnasium.make``, SB3 and RL Zoo (``--gym-packages sb3_cfp.envs``). Registration is cheap: entry
points are strings, and the simulators (ogbench, robosuite) are imported only when an env is made.
"""

from sb3_cfp.envs.registration import register_envs

register_envs()

__all__ = ["register_envs"]
