from sb3_cfp.qc.policies import MlpPolicy, QCPolicy
from sb3_cfp.qc.qc import QC, QC_CFP

__all__ = ["QC", "QC_CFP", "MlpPolicy", "QCPolicy"]
