"""The documentation: every algorithm page has SB3's sections and runs its example; the Sphinx build is clean."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from sb3_cfp import registry

DOCS = Path(__file__).resolve().parents[1] / "docs"
ALGORITHM_PAGES = sorted((DOCS / "modules").glob("*.md"))
SECTIONS = ("Notes", "Can I use?", "Example", "Results", "How to replicate", "Parameters")
"""The sections of an algorithm page, in order (SB3's page template)."""

_PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```$", re.MULTILINE | re.DOTALL)


def python_blocks(page: Path) -> list[str]:
    """The fenced ```python blocks of a markdown page."""
    return _PYTHON_BLOCK.findall(page.read_text())


def test_one_page_per_family() -> None:
    assert [page.stem for page in ALGORITHM_PAGES] == sorted(registry.FAMILIES)


@pytest.mark.parametrize("page", ALGORITHM_PAGES, ids=lambda page: page.stem)
def test_algorithm_page_layout(page: Path) -> None:
    text = page.read_text()
    headings = re.findall(r"^## (.+)$", text, re.MULTILINE)
    assert [h for h in headings if h in SECTIONS] == list(SECTIONS), headings
    documented = set(re.findall(r"^\.\. autoclass:: sb3_cfp\.(\w+)$", text, re.MULTILINE))
    expected = {entry.class_name for entry in registry.ENTRIES if entry.family == page.stem}
    assert expected <= documented, f"{page.name} documents {documented}, not {expected}"
    results = text.split("## Results", 1)[1].split("\n## ", 1)[0]
    assert "(../results.md)" in results
    replicate = text.split("## How to replicate", 1)[1].split("\n## ", 1)[0]
    assert "python -m sb3_cfp.train" in replicate and f"--algo {page.stem}" in replicate
    assert len(python_blocks(page)) == 1, "one runnable example per page"


@pytest.fixture(scope="module")
def example_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One working directory for every example, so that the dataset they generate is made once."""
    return tmp_path_factory.mktemp("docs_examples")


@pytest.mark.parametrize("page", ALGORITHM_PAGES, ids=lambda page: page.stem)
def test_algorithm_page_example_runs(page: Path, example_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("ogbench")
    monkeypatch.chdir(example_dir)
    (code,) = python_blocks(page)
    namespace: dict = {"__name__": "__main__"}
    exec(compile(code, str(page), "exec"), namespace)  # noqa: S102 (the page's own example)
    model = namespace["model"]
    assert type(model).__name__ == next(e.class_name for e in registry.ENTRIES if e.key == f"{page.stem}_cfp")
    assert model.phase == "online"
    assert isinstance(namespace["mean_reward"], float)


@pytest.mark.slow
def test_sphinx_build_has_no_warnings(tmp_path: Path) -> None:
    pytest.importorskip("sphinx")
    pytest.importorskip("furo")
    pytest.importorskip("myst_parser")
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(tmp_path)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
