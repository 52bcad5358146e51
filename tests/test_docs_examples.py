"""The README's and the docs pages' examples run as written, at tiny budgets.

How the budgets shrink (nothing in the examples reads a test-only setting): each page's commands and code run in
order in a fresh directory, as a reader would paste them, after two substitutions:

- in the data commands (``python -m sb3_cfp.sources.<source> ... --out data/...``, the lines that write under
  ``data/``), ``--num-episodes`` / ``--episodes`` become 2; other shell lines are not run (installs, long jobs);
- in the Python blocks, the budget arguments of :data:`TINY` (``offline_steps=``, ``warmup_steps=``, the
  diagnostics' ``n_episodes=`` and ``reference_steps=``, the first argument of ``.learn(...)``) become tiny numbers,
  by rewriting the block's syntax tree.

A page's blocks run in one namespace, as pasted into one session. The algorithm pages' examples run in
``tests/test_docs.py``; every other page with a Python example is in :data:`RUNNABLE`.
"""

from __future__ import annotations

import ast
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_BLOCK = re.compile(r"^```(python|bash)\n(.*?)^```$", re.MULTILINE | re.DOTALL)
TINY: dict[str, int] = {"offline_steps": 4, "warmup_steps": 2, "learn": 8, "n_episodes": 2, "reference_steps": 4}
"""The budget each budget-bearing argument is set to."""
DATA_EPISODES = 2
"""Episodes of every data command."""

RUNNABLE = [
    pytest.param("README.md", marks=pytest.mark.slow),  # three data commands, robosuite's among them
    "docs/index.md",
    pytest.param("docs/robomimic.md", marks=pytest.mark.slow),
    pytest.param("docs/experiments.md", marks=pytest.mark.slow),  # the tiny grid, as written (its own budget)
    pytest.param("docs/diagnostics.md", marks=pytest.mark.slow),  # cube demos, rollouts of 500 steps
    "docs/minari.md",
    pytest.param("docs/ogbench.md", marks=pytest.mark.slow),  # two play episodes of 1000 steps
    pytest.param("docs/reliability.md", marks=pytest.mark.slow),  # scene play data, three models
]


def blocks(page: Path) -> list[tuple[str, str]]:
    """``(language, code)`` of each ```python / ```bash block of a page, in order."""
    return _BLOCK.findall(page.read_text())


def data_commands(script: str) -> list[list[str]]:
    """The data commands of a bash block (``python -m sb3_cfp.sources...`` writing under ``data/``), shrunk."""
    commands = []
    for line in script.replace("\\\n", " ").splitlines():
        words = shlex.split(line.split("#", 1)[0])
        while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # VAR=value prefixes
            words.pop(0)
        if words[:2] != ["python", "-m"] or not words[2:3] or not words[2].startswith("sb3_cfp.sources."):
            continue
        if "--out" not in words:
            continue
        if not words[words.index("--out") + 1].startswith("data/"):
            continue
        for flag in ("--num-episodes", "--episodes"):
            if flag in words:
                words[words.index(flag) + 1] = str(DATA_EPISODES)
        commands.append([sys.executable, *words[1:]])
    return commands


class _Shrink(ast.NodeTransformer):
    """Set the budget arguments of :data:`TINY` to their tiny values."""

    def visit_Call(self, node: ast.Call) -> ast.Call:
        self.generic_visit(node)
        for keyword in node.keywords:
            if keyword.arg in TINY:
                keyword.value = ast.Constant(TINY[keyword.arg])
        if isinstance(node.func, ast.Attribute) and node.func.attr == "learn" and node.args:
            node.args[0] = ast.Constant(TINY["learn"])
        return node


def shrink(code: str) -> str:
    """``code`` with tiny budgets (:class:`_Shrink`)."""
    return ast.unparse(ast.fix_missing_locations(_Shrink().visit(ast.parse(code))))


def run_page(page: Path, workdir: Path) -> dict:
    """Run a page's data commands and Python blocks in order in ``workdir``; return the Python namespace."""
    namespace: dict = {"__name__": "__main__"}
    for language, code in blocks(page):
        if language == "bash":
            for command in data_commands(code):
                subprocess.run(command, cwd=workdir, check=True, capture_output=True, timeout=300)
        else:
            exec(compile(shrink(code), str(page), "exec"), namespace)  # noqa: S102 (the page's own example)
    return namespace


def test_shrink_sets_the_budgets() -> None:
    code = "model = A(offline_steps=1_000_000, warmup_steps=10_000, alpha=3)\nmodel.learn(1_000_000, progress_bar=True)"
    shrunk = shrink(code)
    assert "offline_steps=4" in shrunk and "warmup_steps=2" in shrunk and "alpha=3" in shrunk
    assert "model.learn(8, progress_bar=True)" in shrunk


def test_data_commands_are_shrunk_and_only_write_under_data() -> None:
    script = (
        "python -m sb3_cfp.sources.ogbench demos --env X --num-episodes 100 --out data/x  # note\n"
        "python -m sb3_cfp.sources.ogbench generate --env cube-double --num-episodes 1000 --out ~/.ogbench/data\n"
        "pip install torch\n"
    )
    assert data_commands(script) == [
        [sys.executable, "-m", "sb3_cfp.sources.ogbench", "demos", "--env", "X", "--num-episodes", "2", "--out",
         "data/x"]
    ]  # fmt: skip


@pytest.mark.parametrize("name", RUNNABLE)
def test_page_examples_run(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    page = REPO / name
    assert any(language == "python" for language, _ in blocks(page)), f"{name} has no Python example"
    pytest.importorskip("ogbench")
    if "robomimic" in name or name == "README.md":
        pytest.importorskip("robosuite")
    if "minari" in name:
        pytest.importorskip("minari")
        pytest.importorskip("gymnasium_robotics")
    if "experiments" in name:
        pytest.importorskip("rliable")
        (tmp_path / "experiments").symlink_to(REPO / "experiments")
    monkeypatch.chdir(tmp_path)
    namespace = run_page(page, tmp_path)
    model = namespace.get("model")
    assert model is None or model.phase == "online"
