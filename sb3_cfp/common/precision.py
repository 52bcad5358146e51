"""Compute precision of the networks: fp32, or bf16 matmuls with fp32 master weights.

The modules keep fp32 parameters (saved as before); with ``precision="bf16"`` their forwards cast the inputs and
the weights of every *hidden* layer to bf16 for the matmul (the cast is part of the autograd graph, so the fp32
master weights receive the gradients and the optimiser state stays fp32). LayerNorm statistics, the output layers
(Q values, velocities, one-step actions), the Euler state, the losses and the TD targets stay fp32: a Q value near
-100 has a resolution of 0.5 in bf16, far more than a TD error.

The GELU is the references' tanh approximation. Under ``torch.compile`` it is written in the algebraically equal
form ``x * sigmoid(2u)``, which Inductor vectorises much better than ``tanh`` on CPU.
"""

from __future__ import annotations

import torch as th
from torch.nn import functional as F

PRECISIONS: tuple[str, ...] = ("fp32", "bf16")

_SQRT_2_OVER_PI = 0.7978845608028654
_GELU_CUBIC = 0.044715


def check_precision(precision: str) -> str:
    """``precision``: 'fp32' or 'bf16'.

    :param precision: the value
    :raises ValueError: naming the accepted values
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    return precision


def compute_dtype(precision: str) -> th.dtype:
    """The dtype of the hidden-layer matmuls of a precision.

    :param precision: 'fp32' or 'bf16'
    """
    return th.bfloat16 if precision == "bf16" else th.float32


def gelu_tanh(x: th.Tensor) -> th.Tensor:
    """GELU, tanh approximation (``jax.nn.gelu``'s default): ``F.gelu`` eagerly, ``x * sigmoid(2u)`` when compiled.

    :param x: pre-activations
    """
    if th.compiler.is_compiling():
        xf = x.float()
        return (xf * th.sigmoid(2.0 * _SQRT_2_OVER_PI * (xf + _GELU_CUBIC * xf * xf * xf))).to(x.dtype)
    return F.gelu(x, approximate="tanh")


def cast(tensor: th.Tensor, dtype: th.dtype, detach: bool = False) -> th.Tensor:
    """``tensor`` in ``dtype`` (no copy when it already is), optionally detached from the autograd graph.

    :param tensor: a parameter or an activation
    :param dtype: the target dtype
    :param detach: cut the gradient to ``tensor`` (the critic's parameters in the actor's Q-loss)
    """
    tensor = tensor.detach() if detach else tensor
    return tensor if tensor.dtype == dtype else tensor.to(dtype)
