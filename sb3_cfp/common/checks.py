"""Value checks of hyperparameters (counts, reals, choices, ``q_agg``, ``offline_ratio``) and the stack level of
the library's warnings.

The module imports numpy only, so the networks, the flow maths and the toy that use these checks load neither
gymnasium nor Stable-Baselines3. The checks that need those are in :mod:`sb3_cfp.common.validation`. Errors
name the parameter and the value, so a bad YAML entry or keyword argument is found at once.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _package_folder(name: str) -> str:
    """The folder of an installed package, with a trailing slash, found on the path without importing the package.

    :param name: the package
    :raises ImportError: when it is not installed
    """
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ImportError(f"{name} is not installed")
    return f"{Path(spec.origin).resolve().parent}/"


_LIBRARY_DIRS: tuple[str, ...] = (_package_folder("sb3_cfp"), _package_folder("stable_baselines3"))
"""sb3_cfp's and Stable-Baselines3's package folders: the frames a warning skips to reach the user's line."""


def user_stacklevel() -> int:
    """The ``warnings.warn`` ``stacklevel`` of the first frame outside sb3_cfp and Stable-Baselines3.

    Call it from the function that warns: the warning then points at the user's line (``model = FQL(...)``,
    ``model.predict(...)``) however deep in the library it was raised (``skip_file_prefixes`` needs Python 3.12).
    """
    frame, level = sys._getframe(1), 1
    while frame.f_back is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(_LIBRARY_DIRS):
        frame, level = frame.f_back, level + 1
    return level


Q_AGGREGATIONS: tuple[str, ...] = ("mean", "min")
"""How an ensemble's values are aggregated in TD targets and best-of-N scores ('mean': the references' default)."""


def check_count(name: str, value: Any, minimum: int) -> int:
    """An integer hyperparameter ``>= minimum`` (integral floats such as YAML's ``1e6`` are accepted).

    :param name: parameter name for the error message
    :param value: the value
    :param minimum: smallest allowed value
    :raises ValueError: naming the parameter
    """
    integral = isinstance(value, (int, np.integer)) or (isinstance(value, float) and value.is_integer())
    if isinstance(value, bool) or not integral:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_real(name: str, value: Any, low: float, high: float, low_open: bool = False) -> float:
    """A real hyperparameter in ``[low, high]`` (``(low, high]`` with ``low_open``); NaN and inf are rejected.

    :param name: parameter name for the error message
    :param value: the value
    :param low: lower bound
    :param high: upper bound
    :param low_open: exclude ``low`` itself
    :raises ValueError: naming the parameter
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < low or value > high or (low_open and value == low):
        bracket = "(" if low_open else "["
        raise ValueError(f"{name} must lie in {bracket}{low}, {high}], got {value}")
    return value


def check_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    """One of a fixed set of strings.

    :param name: parameter name for the error message
    :param value: the value
    :param choices: the allowed values
    :raises ValueError: naming the parameter and the choices
    """
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")
    return str(value)


def check_q_agg(value: Any) -> str:
    """``q_agg``: 'mean' or 'min'.

    :param value: the value
    """
    if value not in Q_AGGREGATIONS:
        raise ValueError(f"q_agg must be 'mean' or 'min', got {value!r}")
    return str(value)


def check_offline_ratio(value: Any) -> float | None:
    """``offline_ratio``: None (uniform over all stored transitions) or a fraction in [0, 1].

    :param value: the value
    """
    return None if value is None else check_real("offline_ratio", value, 0.0, 1.0)


def check_positive_real(name: str, value: Any) -> float:
    """A finite real ``> 0`` (learning rates).

    :param name: parameter name
    :param value: the value
    """
    return check_real(name, value, 0.0, math.inf, low_open=True)


def check_non_negative_real(name: str, value: Any) -> float:
    """A finite real ``>= 0`` (loss weights such as ``alpha``).

    :param name: parameter name
    :param value: the value
    """
    return check_real(name, value, 0.0, math.inf)
