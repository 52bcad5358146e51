"""The command lines: console scripts, fast help without torch, plain-text help with defaults, RL Zoo's flags."""

from __future__ import annotations

import argparse
import configparser
import importlib
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from sb3_cfp.cli import DefaultsHelpFormatter, StoreDict, add_deprecated, parse_key_values, plain_text
from sb3_cfp.zoo.help import zoo_arguments

REPO = Path(__file__).resolve().parents[1]


def console_scripts() -> dict[str, str]:
    """``name -> module:function`` of setup.cfg's console scripts."""
    config = configparser.ConfigParser()
    config.read(REPO / "setup.cfg")
    lines = config["options.entry_points"]["console_scripts"].strip().splitlines()
    return dict(tuple(part.strip() for part in line.split("=")) for line in lines)  # type: ignore[misc]


SCRIPTS = console_scripts()


def test_every_command_line_has_a_console_script() -> None:
    assert set(SCRIPTS) == {"sb3-cfp-quickstart", "sb3-cfp-train", "sb3-cfp-enjoy", "sb3-cfp-experiments",
                            "sb3-cfp-diagnostics"}  # fmt: skip
    for target in SCRIPTS.values():
        module, function = target.split(":")
        assert callable(getattr(importlib.import_module(module), function)), target


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_imports_no_deep_learning_stack_and_is_plain_text(name: str) -> None:
    module, function = SCRIPTS[name].split(":")
    code = (
        f"import sys; from {module} import {function}; sys.argv = [{name!r}, '--help']\n"
        f"try:\n    {function}()\nexcept SystemExit:\n    pass\n"
        "print('IMPORTED', sorted(m for m in ('torch', 'stable_baselines3', 'rl_zoo3', 'optuna') if m in sys.modules))"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "IMPORTED []" in proc.stdout  # torch alone takes 1.3 s on an idle core
    text = proc.stdout
    assert f"usage: {name}" in text and "``" not in text and ":class:" not in text and ":func:" not in text


def _real_zoo_parser(command: str) -> argparse.ArgumentParser:
    """The parser RL Zoo builds inside ``train()`` / ``enjoy()``, caught before it parses anything."""
    module = importlib.import_module(f"rl_zoo3.{command}")

    class CaughtError(Exception):
        pass

    original = argparse.ArgumentParser.parse_args

    def catch(self: argparse.ArgumentParser, *args: object, **kwargs: object) -> None:
        raise CaughtError(self)

    argparse.ArgumentParser.parse_args = catch  # type: ignore[assignment]
    try:
        getattr(module, command)()
    except CaughtError as caught:
        return caught.args[0]
    finally:
        argparse.ArgumentParser.parse_args = original  # type: ignore[method-assign]
    raise AssertionError(f"rl_zoo3.{command}.{command}() built no parser")


@pytest.mark.parametrize("command", ["train", "enjoy"])
def test_zoo_help_lists_exactly_rl_zoos_flags(command: str) -> None:
    real = _real_zoo_parser(command)
    expected = [(a.option_strings, a.default, a.help) for a in real._actions if a.option_strings]
    expected = [e for e in expected if e[0] != ["-h", "--help"]]
    read = [(names, keywords.get("default"), keywords.get("help")) for names, keywords in zoo_arguments(command)]
    assert read == expected


def test_train_help_shows_sb3_cfps_defaults(capsys) -> None:
    from sb3_cfp.train import main

    main(["--algo", "fql", "--help"])
    text = capsys.readouterr().out
    assert "(default: 25000; for sb3-cfp's algorithms: 100000)" in " ".join(text.split())
    assert "-n N_TIMESTEPS" in text and "fql_cfp" in text


def test_defaults_formatter_shows_zero_and_skips_unset() -> None:
    parser = argparse.ArgumentParser(formatter_class=DefaultsHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="the seed")
    parser.add_argument("--out", default=None, help="where")
    parser.add_argument("--flag", action="store_true", help="a switch")
    text = parser.format_help()
    assert "the seed (default: 0)" in text and "where\n" in text and "a switch\n" in text


def test_plain_text_turns_rest_into_readable_text() -> None:
    doc = "Uses :class:`~sb3_cfp.common.callbacks.PhaseEvalCallback` and ``--eval-freq``. Example::"
    assert plain_text(doc) == "Uses `PhaseEvalCallback` and `--eval-freq`. Example:"


def test_key_values_as_rl_zoo_reads_them() -> None:
    assert parse_key_values(["max_episode_steps:200", "name:cube", "flag:True"], "--env-kwargs") == {
        "max_episode_steps": 200, "name": "cube", "flag": True}  # fmt: skip
    with pytest.raises(ValueError, match="--env-kwargs takes key:value pairs, got 'oops'"):
        parse_key_values(["oops"], "--env-kwargs")
    parser = argparse.ArgumentParser()
    parser.add_argument("--env-kwargs", nargs="+", action=StoreDict)
    with pytest.raises(SystemExit):
        parser.parse_args(["--env-kwargs", "oops"])


def test_a_deprecated_name_warns_and_sets_the_new_option() -> None:
    parser = argparse.ArgumentParser()
    new = parser.add_argument("--eval-freq", type=int, default=5)
    add_deprecated(parser, "--eval-every", new)
    with pytest.warns(FutureWarning, match="--eval-every is deprecated; use --eval-freq"):
        assert parser.parse_args(["--eval-every", "7"]).eval_freq == 7
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert parser.parse_args([]).eval_freq == 5 and parser.parse_args(["--eval-freq", "3"]).eval_freq == 3
    assert "--eval-every" not in parser.format_help()
