"""What the command lines share: help that shows the defaults, deprecated option names, RL Zoo's ``key:value``.

Every CLI of the package (``sb3-cfp-quickstart``, ``sb3-cfp-train``, ``sb3-cfp-experiments``,
``sb3-cfp-diagnostics``) names the same thing the same way, with RL Zoo's name where RL Zoo has one
(``docs/cli.md`` maps each option to its counterparts). This module imports nothing heavy, so that ``--help``
answers at once.
"""

from __future__ import annotations

import argparse
import ast
import json
import re
import warnings
from collections.abc import Sequence
from typing import Any


class DefaultsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's line breaks and appends ``(default: ...)`` to every option that has a default.

    Options whose default is None, False or suppressed get nothing (their help says what happens without them), and
    a help text that already names its default is left alone.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        unset = action.default is None or action.default is False or action.default is argparse.SUPPRESS
        if "default" in text or unset or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def plain_text(doc: str) -> str:
    """A reST docstring as plain text for ``--help``: roles and double backquotes become single backquotes.

    ``:class:`~a.b.C``` becomes ```C```, ````x```` becomes ```x```, and a paragraph ending in ``::`` ends in ``:``.

    :param doc: the docstring
    """
    text = re.sub(r":[a-z]+:`~?(?:[\w.]*\.)?([^`]+)`", r"`\1`", doc)
    text = text.replace("``", "`")
    return re.sub(r"::$", ":", text, flags=re.MULTILINE)


class DeprecatedAlias(argparse.Action):
    """An old option name that still works and warns, once per use, with the name that replaces it.

    Give it the ``dest`` of the new option; for an old switch that stood for one value of the new option (e.g.
    ``--sequential`` for ``--workers 1``) give ``nargs=0`` and that value as ``const``. It is left out of ``--help``.

    :param option_strings: the old name(s)
    :param dest: the new option's destination
    :param new: the new option's name, for the warning
    :param nargs: as for the new option (0: a switch that stores ``const``)
    :param const: the value a switch stands for
    :param kwargs: other ``add_argument`` arguments (``type``, ``choices``, ...)
    """

    def __init__(
        self, option_strings: Sequence[str], dest: str, new: str, nargs: Any = None, const: Any = None, **kwargs: Any
    ) -> None:
        kwargs.setdefault("help", argparse.SUPPRESS)
        kwargs.setdefault("default", argparse.SUPPRESS)
        super().__init__(option_strings, dest, nargs=nargs, const=const, **kwargs)
        self.new = new

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option: str | None = None
    ) -> None:
        shown = f"{self.new} {self.const}" if self.nargs == 0 else self.new
        warnings.warn(f"{option} is deprecated; use {shown}", FutureWarning, stacklevel=2)
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def add_deprecated(parser: argparse.ArgumentParser, old: str, new: argparse.Action, **kwargs: Any) -> None:
    """Add ``old`` as a deprecated name of the option ``new`` (same ``dest``, ``type`` and ``nargs``).

    :param parser: the parser (or argument group)
    :param old: the old option string, e.g. ``--online-steps``
    :param new: the action ``add_argument`` returned for the new option
    :param kwargs: overrides, e.g. ``nargs=0, const=1`` for an old switch
    """
    settings: dict[str, Any] = dict(type=new.type, nargs=new.nargs, choices=new.choices) | kwargs
    if settings["nargs"] == 0:
        settings.pop("type"), settings.pop("choices")
    parser.add_argument(old, action=DeprecatedAlias, dest=new.dest, new=new.option_strings[-1], **settings)


class StoreDict(argparse.Action):
    """RL Zoo's ``key:value`` arguments (``--env-kwargs max_episode_steps:200 render_mode:None``) as a dict.

    Values are Python literals (read with :func:`ast.literal_eval`, never evaluated as code); a value that is not a
    literal stays a string. One JSON object (``'{"max_episode_steps": 200}'``), the form used before, is still read,
    with a deprecation warning.
    """

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option: str | None = None
    ) -> None:
        try:
            setattr(namespace, self.dest, parse_key_values(list(values), option or self.dest))
        except ValueError as exc:
            raise argparse.ArgumentError(self, str(exc)) from None


def parse_key_values(tokens: list[str], option: str) -> dict[str, Any]:
    """``["a:1", "b:x"]`` -> ``{"a": 1, "b": "x"}`` (see :class:`StoreDict`).

    :param tokens: the command-line values
    :param option: the option's name, for messages
    :raises ValueError: for a token without ``:``, or JSON that does not parse
    """
    if len(tokens) == 1 and tokens[0].lstrip().startswith("{"):
        warnings.warn(f"a JSON object for {option} is deprecated; use key:value pairs", FutureWarning, stacklevel=3)
        return json.loads(tokens[0])
    result: dict[str, Any] = {}
    for token in tokens:
        key, sep, value = token.partition(":")
        if not sep or not key:
            raise ValueError(f"{option} takes key:value pairs, got {token!r}")
        try:
            result[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            result[key] = value
    return result
