from sb3_cfp.qcfql_nstep.policies import MlpPolicy, QCFQLNStepPolicy
from sb3_cfp.qcfql_nstep.qcfql_nstep import QCFQLNStep, QCFQLNStep_CFP

__all__ = ["QCFQLNStep", "QCFQLNStep_CFP", "MlpPolicy", "QCFQLNStepPolicy"]
