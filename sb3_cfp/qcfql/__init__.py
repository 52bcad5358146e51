from sb3_cfp.qcfql.policies import MlpPolicy, QCFQLPolicy
from sb3_cfp.qcfql.qcfql import QCFQL, QCFQL_CFP

__all__ = ["QCFQL", "QCFQL_CFP", "MlpPolicy", "QCFQLPolicy"]
