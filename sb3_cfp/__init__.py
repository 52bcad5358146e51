"""sb3-cfp: flow-policy offline-to-online RL and Critic-Free Pretraining (CFP) for Stable-Baselines3.

Eight algorithms: {FQL, QC, QCFQL, QCFQLNStep} x {conventional O2O, ``*_CFP``}.
Importing the package registers the project's gymnasium env ids (:mod:`sb3_cfp.envs`).
"""

import sb3_cfp.envs  # noqa: F401  (gymnasium registration)
from sb3_cfp.common.callbacks import OfflinePhase, ResetCriticAndWarmup, reset_critic_and_warmup
from sb3_cfp.fql import FQL, FQL_CFP
from sb3_cfp.qc import QC, QC_CFP
from sb3_cfp.qcfql import QCFQL, QCFQL_CFP
from sb3_cfp.qcfql_nstep import QCFQLNStep, QCFQLNStep_CFP
from sb3_cfp.version import __version__

ALGORITHMS = {
    "fql": FQL,
    "fql_cfp": FQL_CFP,
    "qc": QC,
    "qc_cfp": QC_CFP,
    "qcfql": QCFQL,
    "qcfql_cfp": QCFQL_CFP,
    "qcfql_nstep": QCFQLNStep,
    "qcfql_nstep_cfp": QCFQLNStep_CFP,
}

__all__ = [
    "ALGORITHMS",
    "FQL",
    "FQL_CFP",
    "QC",
    "QCFQL",
    "QCFQLNStep",
    "QCFQLNStep_CFP",
    "QCFQL_CFP",
    "QC_CFP",
    "OfflinePhase",
    "ResetCriticAndWarmup",
    "__version__",
    "reset_critic_and_warmup",
]
