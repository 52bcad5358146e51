from sb3_cfp.fql.fql import FQL, FQL_CFP
from sb3_cfp.fql.policies import FQLPolicy, MlpPolicy

__all__ = ["FQL", "FQL_CFP", "FQLPolicy", "MlpPolicy"]
