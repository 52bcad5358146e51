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

import platform
import warnings
from pathlib import Path

import torch as th
from torch.nn import functional as F

from sb3_cfp.common.checks import user_stacklevel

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


NATIVE_BF16_FLAGS: tuple[str, ...] = ("amx_bf16", "avx512_bf16")
"""x86 CPU flags (as ``/proc/cpuinfo`` names them) of hardware bf16 matmuls; without either, bf16 is emulated."""


def read_cpuinfo() -> str | None:
    """The text of ``/proc/cpuinfo``, or ``None`` where there is none (not Linux)."""
    path = Path("/proc/cpuinfo")
    return path.read_text(errors="replace") if path.is_file() else None


def cpu_flags(cpuinfo: str | None = None) -> set[str] | None:
    """The CPU's feature flags from ``/proc/cpuinfo`` text, or ``None`` where they cannot be read.

    :param cpuinfo: the text to parse (default: :func:`read_cpuinfo`)
    """
    cpuinfo = read_cpuinfo() if cpuinfo is None else cpuinfo
    if cpuinfo is None:
        return None
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            return set(value.split())
    return None


def bf16_is_emulated(flags: set[str] | None = None, machine: str | None = None) -> bool | None:
    """Whether bf16 matmuls run without hardware support on this x86 CPU.

    ``True`` on an x86 CPU whose flags name neither AMX-BF16 nor AVX512-BF16 (on such a CPU an FQL update at 4x512
    measured 10-14x slower in bf16 than in fp32, see docs/benchmarks.md); ``False`` where one of them is present;
    ``None`` where it is not known (not x86, or no flags to read).

    :param flags: the CPU flags (default: :func:`cpu_flags`)
    :param machine: ``platform.machine()`` (default: this machine's)
    """
    machine = (machine or platform.machine()).lower()
    if machine not in ("x86_64", "amd64", "i386", "i686"):
        return None
    flags = cpu_flags() if flags is None else flags
    if flags is None:
        return None
    return not any(flag in flags for flag in NATIVE_BF16_FLAGS)


def warn_if_bf16_emulated(precision: str, device: th.device | str) -> bool:
    """Warn when ``precision='bf16'`` is asked for on a CPU that emulates bf16 (it works, but is far slower).

    :param precision: the model's precision
    :param device: the model's device
    :return: whether it warned
    """
    if precision != "bf16" or th.device(device).type != "cpu" or not bf16_is_emulated():
        return False
    warnings.warn(
        "precision='bf16' on a CPU without AMX-BF16 or AVX512-BF16 (torch reports "
        f"{th.backends.cpu.get_cpu_capability()}): bf16 matmuls are emulated here, and an update was measured "
        "10-14x slower in bf16 than in fp32 on such a CPU. The results are correct but slow; use precision='fp32'.",
        UserWarning,
        stacklevel=user_stacklevel(),
    )
    return True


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
