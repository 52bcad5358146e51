"""``--help`` of ``sb3-cfp-train`` / ``sb3-cfp-enjoy`` without importing RL Zoo.

RL Zoo builds its parser inside ``rl_zoo3.train.train()`` (``rl_zoo3.enjoy.enjoy()``), after importing torch, SB3
and optuna: 3 s on an idle core, more than 15 s on a busy one, for a help text. :func:`zoo_help_parser` reads the
``parser.add_argument(...)`` calls from the installed RL Zoo's source instead (with :mod:`ast`, nothing is
executed), so the help lists exactly the installed version's flags, with the defaults sb3-cfp sets for its own
algorithms. It only prints help: a real run is parsed by RL Zoo itself.
"""

from __future__ import annotations

import argparse
import ast
import builtins
import importlib.util
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_cfp.cli import DefaultsHelpFormatter

_TYPES = frozenset({"int", "float", "str", "bool"})


def zoo_source(command: str) -> Path:
    """The installed ``rl_zoo3/<command>.py``, found without importing ``rl_zoo3``.

    :param command: ``train`` or ``enjoy``
    :raises ModuleNotFoundError: when RL Zoo is not installed
    """
    spec = importlib.util.find_spec("rl_zoo3")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("rl_zoo3 is not installed: pip install 'sb3-cfp[zoo]'")
    return Path(next(iter(spec.submodule_search_locations))) / f"{command}.py"


def zoo_arguments(command: str) -> list[tuple[list[str], dict[str, Any]]]:
    """The ``(names, keywords)`` of every ``parser.add_argument`` call in RL Zoo's ``<command>()`` function.

    Keywords that are not literals are dropped, except ``type`` of a builtin (``int``, ...); a computed ``choices``
    (``--algo``'s list of RL Zoo's algorithms) is replaced by ``metavar``.

    :param command: ``train`` or ``enjoy``
    :raises LookupError: when the source holds no such function or no ``add_argument`` call in it
    """
    tree = ast.parse(zoo_source(command).read_text())
    function = next((n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == command), None)
    if function is None:
        raise LookupError(f"rl_zoo3/{command}.py defines no {command}(): this RL Zoo version is not supported")
    arguments = []
    for node in ast.walk(function):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
            continue
        if node.func.attr != "add_argument":
            continue
        names = [ast.literal_eval(arg) for arg in node.args]
        keywords: dict[str, Any] = {}
        for keyword in node.keywords:
            value = keyword.value
            if keyword.arg == "type" and isinstance(value, ast.Name) and value.id in _TYPES:
                keywords["type"] = getattr(builtins, value.id)
            elif keyword.arg == "choices" and not isinstance(value, (ast.List, ast.Tuple)):
                keywords["metavar"] = names[-1].lstrip("-").upper().replace("-", "_")
            elif keyword.arg is not None:
                try:
                    keywords[keyword.arg] = ast.literal_eval(value)
                except ValueError:
                    continue  # e.g. action=StoreDict: the help only needs the names and the text
        arguments.append((names, keywords))
    if not arguments:
        raise LookupError(f"no add_argument call in rl_zoo3/{command}.py: this RL Zoo version is not supported")
    return arguments


def zoo_help_parser(
    command: str,
    prog: str,
    description: str,
    flow_defaults: Mapping[str, Any] = {},
    algos: Sequence[str] = (),
) -> argparse.ArgumentParser:
    """A parser with RL Zoo's ``<command>`` flags and help texts, for ``--help`` only.

    :param command: ``train`` or ``enjoy``
    :param prog: the program name shown
    :param description: the text above the flags
    :param flow_defaults: destination -> the default sb3-cfp sets for its algorithms (shown beside RL Zoo's)
    :param algos: sb3-cfp's algorithm keys, named in ``--algo``'s help
    """
    parser = argparse.ArgumentParser(prog=prog, description=description, formatter_class=DefaultsHelpFormatter)
    for names, keywords in zoo_arguments(command):
        action = parser.add_argument(*names, **keywords)
        if action.dest in flow_defaults:
            action.help = f"{action.help} (default: {action.default}; for sb3-cfp's algorithms: "
            action.help += f"{flow_defaults[action.dest]})"
        if action.dest == "algo" and algos:
            action.help = f"{action.help}: RL Zoo's, and sb3-cfp's {', '.join(algos)} (default: {action.default})"
    return parser
