"""QC: action-chunked Q-learning with a best-of-N flow policy (arXiv:2507.07969), O2O and CFP.

- Actor: only the BC flow loss ``L_Flow(theta)`` on chunks, per-step ``valid`` mask. **No** Q-gradient reaches
  the actor ("only QC does not apply backpropagation").
- Policy: best-of-N over flow samples scored by the online critic (the QC candidates and selection rule of the paper's
  Implementation appendix).
- Critic: the QC critic loss, the h-step TD target with ``a^{i*}_{t+h}`` chosen by the online critic and valued by
  the target critic.

CFP (``QC_CFP``): offline, ``L_Flow`` only ("QC naturally shares the same training approach as CFP"); the O2O
offline phase additionally trains the critic with best-of-N targets, which CFP drops. Warm-up/online as O2O.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th

from sb3_cfp.common.base import FlowOffPolicyAlgorithm
from sb3_cfp.common.buffers import ChunkSamples
from sb3_cfp.common.flow import flow_matching_loss
from sb3_cfp.common.policies import FlowPolicy
from sb3_cfp.common.validation import check_count
from sb3_cfp.qc.policies import QCPolicy


class QC(FlowOffPolicyAlgorithm):
    """QC (best-of-N), conventional offline-to-online.

    :param policy: 'MlpPolicy' or a :class:`~sb3_cfp.qc.policies.QCPolicy` subclass
    :param env: environment or env id
    :param num_samples: best-of-N candidates N (the paper's task-specific hyperparameters table)
    :param kwargs: see :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm` (default ``horizon=5``)
    """

    policy_aliases: ClassVar[dict[str, type[FlowPolicy]]] = {"MlpPolicy": QCPolicy}
    default_horizon: ClassVar[int] = 5

    def __init__(self, policy: str | type[FlowPolicy], env: Any, num_samples: int = 32, **kwargs: Any) -> None:
        self.num_samples = check_count("num_samples", num_samples, 1)
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        policy_kwargs["num_samples"] = self.num_samples
        super().__init__(policy, env, policy_kwargs=policy_kwargs, **kwargs)

    def _actor_loss(self, batch: ChunkSamples, q_loss: bool) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        loss = flow_matching_loss(self.policy.actor_bc_flow, batch.observations, batch.actions.flatten(1), batch.valid)
        return loss, {"bc_flow_loss": loss.detach()}


class QC_CFP(QC):
    """QC with Critic-Free Pretraining: BC flow only offline, then a fresh critic, warm-up and online."""

    paradigm: ClassVar[str] = "cfp"
