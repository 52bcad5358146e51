"""The whole update as one compiled graph: losses, gradients, the divergence gate, the target update and both Adam
steps (``compile_update=True``).

Eager PyTorch runs an update as several hundred small kernels, each dispatched from Python; at the sizes a CPU study
uses (2 x 128 networks, batch 128) that dispatch, not the arithmetic, is most of the cost. Here one function does the
whole update functionally -- :func:`torch.func.grad_and_value` of the algorithm's ``_losses`` over the trainable
parameters (:func:`torch.func.functional_call`), then the Polyak step of the target and Adam's update written out on
the optimisers' own state tensors -- and :func:`torch.compile` turns it into a single graph (``fullgraph=True``).

- **The same update.** The losses are the algorithm's ``_losses`` (nothing is re-implemented); the random draws are
  made outside, in the eager order (:func:`~sb3_cfp.common.objective.draw_noise`); the target
  moves toward the *pre-update* critic; Adam is PyTorch's (``torch.optim.Adam`` without weight decay or AMSGrad, the
  optimiser of every flow policy), with its state kept in ``optimizer.state`` under PyTorch's names, so saving,
  loading and eager updates carry on from it. Results equal eager ones up to floating-point reassociation.
- **The divergence guard without a host sync.** The graph computes whether the loss and the gradient norm are
  finite and applies the update only if they are and every earlier update was (a device-side flag): nothing
  non-finite is ever applied, and after the first failure no update changes anything. The host reads the flag
  after each call on a CPU (free there) and raises :class:`~sb3_cfp.common.objective.DivergenceError`.
- **Compiled once per graph and machine.** One graph per kind of update (with and without the critic, with and
  without the actor's Q-loss); Inductor's caches (:func:`configure_compile_cache`) make a later process load them
  instead of compiling again.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch as th
from torch import nn

COMPILE_CACHE_ENV = "SB3_CFP_COMPILE_CACHE"
"""Environment variable naming the directory of Inductor's caches (default ``~/.cache/sb3_cfp/inductor``)."""


def configure_compile_cache(directory: str | os.PathLike[str] | None = None) -> Path:
    """Point Inductor's on-disk caches (compiled graphs, kernels, autotuning) at a directory kept across processes.

    Inductor keeps them under ``/tmp`` by default, which a machine may clear; the runs of a grid and later grids then
    each compile for one to two minutes again. A ``TORCHINDUCTOR_CACHE_DIR`` chosen by the user wins; otherwise
    ``directory``, else ``$SB3_CFP_COMPILE_CACHE``, else ``~/.cache/sb3_cfp/inductor``. (Torch writes its default
    into ``TORCHINDUCTOR_CACHE_DIR`` the first time it looks; that value is not taken for a choice.)

    :param directory: the cache directory
    :return: the directory in use
    """
    from torch._inductor.runtime.cache_dir_utils import default_cache_dir

    current = os.environ.get("TORCHINDUCTOR_CACHE_DIR")
    if current is None or os.path.abspath(current) == os.path.abspath(default_cache_dir()):
        chosen = directory or os.environ.get(COMPILE_CACHE_ENV) or Path.home() / ".cache" / "sb3_cfp" / "inductor"
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(Path(chosen).expanduser())
    path = Path(os.environ["TORCHINDUCTOR_CACHE_DIR"])
    path.mkdir(parents=True, exist_ok=True)
    return path


class _Objective(nn.Module):
    """The algorithm's ``_losses`` as a module over the policy's parameters (for ``functional_call``)."""

    def __init__(self, algorithm: Any) -> None:
        super().__init__()
        self.policy = algorithm.policy
        self._losses = algorithm._losses  # a bound method: not a submodule, not saved

    def forward(self, batch: Any, noise: Any, critic: bool, q_loss: bool) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        return self._losses(batch, noise, critic, q_loss)


def check_adam(optimizer: th.optim.Optimizer) -> dict[str, float]:
    """The hyperparameters of a plain Adam optimiser (one group), or a ``ValueError`` naming what is not supported.

    :param optimizer: the actor's or the critic's optimiser
    """
    if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
        raise ValueError(f"compile_update supports torch.optim.Adam with one parameter group, got {optimizer!r}")
    group = optimizer.param_groups[0]
    unsupported = {
        k: group.get(k) for k in ("weight_decay", "amsgrad", "maximize", "capturable", "differentiable") if group.get(k)
    }
    if unsupported:
        raise ValueError(f"compile_update supports Adam without {sorted(unsupported)}, got {unsupported}")
    beta1, beta2 = group["betas"]
    return {"beta1": float(beta1), "beta2": float(beta2), "eps": float(group["eps"])}


def adam_states(optimizer: th.optim.Optimizer, params: Sequence[nn.Parameter]) -> list[tuple[th.Tensor, ...]]:
    """``(step, exp_avg, exp_avg_sq)`` of each parameter in ``optimizer.state``, created as Adam creates them.

    :param optimizer: a :func:`check_adam` optimiser
    :param params: its parameters, in order
    """
    states = []
    for param in params:
        state = optimizer.state[param]
        if not state:
            state["step"] = th.zeros((), dtype=th.float32, device=param.device)
            state["exp_avg"] = th.zeros_like(param, memory_format=th.preserve_format)
            state["exp_avg_sq"] = th.zeros_like(param, memory_format=th.preserve_format)
        if not isinstance(state["step"], th.Tensor):
            state["step"] = th.tensor(float(state["step"]), dtype=th.float32, device=param.device)
        states.append((state["step"], state["exp_avg"], state["exp_avg_sq"]))
    return states


def gated_adam_(
    params: Sequence[th.Tensor],
    grads: Sequence[th.Tensor],
    states: Sequence[tuple[th.Tensor, ...]],
    lr: th.Tensor,
    ok: th.Tensor,
    beta1: float,
    beta2: float,
    eps: float,
) -> None:
    """Adam's update (PyTorch's formula, with bias correction) applied in place where ``ok`` holds.

    :param params: parameters
    :param grads: their gradients
    :param states: their ``(step, exp_avg, exp_avg_sq)``
    :param lr: learning rate (a 0-d tensor: a schedule does not recompile)
    :param ok: 0-d bool tensor: apply the update
    :param beta1: Adam's first beta
    :param beta2: Adam's second beta
    :param eps: Adam's epsilon
    """
    for param, grad, (step, exp_avg, exp_avg_sq) in zip(params, grads, states):
        new_step = step + 1
        new_avg = exp_avg.lerp(grad, 1 - beta1)
        new_sq = exp_avg_sq * beta2 + (1 - beta2) * grad * grad
        denom = new_sq.sqrt() / (1 - beta2**new_step).sqrt() + eps
        new_param = param - (lr / (1 - beta1**new_step)) * new_avg / denom
        for tensor, new in ((param, new_param), (exp_avg, new_avg), (exp_avg_sq, new_sq), (step, new_step)):
            tensor.copy_(th.where(ok, new, tensor))


class CompiledUpdate:
    """One compiled graph per kind of update of ``algorithm`` (see the module docstring).

    :param algorithm: a :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm`
    :param mode: a ``torch.compile`` mode (None: the default)
    :param guard: gate each update on finite losses and gradients (``divergence_guard``)
    """

    def __init__(self, algorithm: Any, mode: str | None = None, guard: bool = True) -> None:
        policy = algorithm.policy
        self.algorithm = algorithm
        self.mode = mode
        self.guard = bool(guard)
        self.hyper = {"actor": check_adam(policy.actor_optimizer), "critic": check_adam(policy.critic_optimizer)}
        self.healthy = th.ones((), dtype=th.bool, device=algorithm.device)
        """False once an update was refused as non-finite (every later one is then refused too, until reset)."""
        self._objective = _Objective(algorithm)
        # the parameter tensors never change (resets and loads write into them): looked up once, not per update
        named = dict(self._objective.named_parameters())
        actor_prefixes = ("policy.actor_bc_flow.", "policy.actor_onestep.")
        self._actor = {n: p for n, p in named.items() if n.startswith(actor_prefixes)}
        self._critic = {n: p for n, p in named.items() if n.startswith("policy.critic.")}
        self._targets = [named["policy.critic_target." + n[len("policy.critic.") :]] for n in self._critic]
        self._graphs: dict[tuple[bool, bool], Callable[..., Any]] = {}
        configure_compile_cache()

    def _graph(self, critic: bool, q_loss: bool) -> Callable[..., Any]:
        key = (critic, q_loss)
        if key not in self._graphs:
            step = self._make_step(critic, q_loss)
            if self.mode is None and self.healthy.device.type == "cpu":
                # Inductor's C++ wrapper: the graph's kernels are called from C++, not from Python (measured faster)
                self._graphs[key] = th.compile(step, fullgraph=True, dynamic=False, options={"cpp_wrapper": True})
            else:
                self._graphs[key] = th.compile(step, fullgraph=True, dynamic=False, mode=self.mode)
        return self._graphs[key]

    def _make_step(self, critic: bool, q_loss: bool) -> Callable[..., Any]:
        objective, tau, hyper, guard = self._objective, float(self.algorithm.tau), self.hyper, self.guard

        def losses(trainable: dict[str, th.Tensor], batch: Any, noise: Any) -> Any:
            return th.func.functional_call(objective, trainable, (batch, noise, critic, q_loss), strict=False)

        grad_and_value = th.func.grad_and_value(losses, has_aux=True)

        def step(
            actor: dict[str, th.Tensor],
            critic_params: dict[str, th.Tensor],
            targets: list[th.Tensor],
            actor_states: list[tuple[th.Tensor, ...]],
            critic_states: list[tuple[th.Tensor, ...]],
            healthy: th.Tensor,
            batch: Any,
            noise: Any,
            lr: th.Tensor,
        ) -> dict[str, th.Tensor]:
            trainable = {**actor, **critic_params} if critic else dict(actor)
            grads, (total, info) = grad_and_value(trainable, batch, noise)
            if guard:
                norms = th.stack([th.linalg.vector_norm(grads[name]) for name in trainable])
                ok = healthy & th.isfinite(total) & th.isfinite(th.linalg.vector_norm(norms))
                healthy.copy_(ok)
            else:
                ok = th.ones_like(healthy)
            with th.no_grad():
                if critic:
                    for target, param in zip(targets, critic_params.values()):
                        target.copy_(th.where(ok, target.lerp(param, tau), target))  # toward the pre-update critic
                    gated_adam_(
                        list(critic_params.values()), [grads[n] for n in critic_params], critic_states, lr, ok,
                        **hyper["critic"],
                    )  # fmt: skip
                gated_adam_(list(actor.values()), [grads[n] for n in actor], actor_states, lr, ok, **hyper["actor"])
            return {**info, "total_loss": total.detach()}

        return step

    def __call__(self, batch: Any, noise: Any, critic: bool, q_loss: bool) -> dict[str, th.Tensor]:
        """One update; returns the logged loss terms (as the eager update does). Check :attr:`healthy` afterwards.

        :param batch: the minibatch
        :param noise: the update's random draws
        :param critic: train the critic (TD loss, target update)
        :param q_loss: include the actor's Q-loss
        """
        policy = self.algorithm.policy
        lr = th.tensor(policy.actor_optimizer.param_groups[0]["lr"], dtype=th.float32, device=self.healthy.device)
        actor, critic_params = self._actor, (self._critic if critic else {})
        info = self._graph(critic, q_loss)(
            actor,
            critic_params,
            self._targets if critic else [],
            adam_states(policy.actor_optimizer, list(actor.values())),
            adam_states(policy.critic_optimizer, list(critic_params.values())) if critic else [],
            self.healthy,
            batch,
            noise,
            lr,
        )
        info.pop("total_loss")
        return info
