"""The import graph of the package follows the rule table of docs/architecture.md (lazy imports included), has no
cycle, and the toy stands apart from Stable-Baselines3."""

from __future__ import annotations

import ast
import graphlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "sb3_cfp"
RULES_DOC = REPO / "docs" / "architecture.md"
_ROW = re.compile(r"^\|\s*`(?P<room>[a-z_]+)`\s*\|(?P<modules>[^|]*)\|(?P<allowed>[^|]*)\|\s*$")


def read_rules(text: str) -> tuple[dict[str, list[str]], dict[str, set[str]]]:
    """``({room: module prefixes}, {room: rooms or module prefixes it may import})`` from the doc's rule table."""
    modules: dict[str, list[str]] = {}
    allowed: dict[str, set[str]] = {}
    for line in text.splitlines():
        match = _ROW.match(line.strip())
        if match is None:
            continue
        room = match["room"]
        modules[room] = re.findall(r"`([a-z0-9_.]+)`", match["modules"])
        allowed[room] = set(re.findall(r"`([a-z0-9_.]+)`", match["allowed"]))
    return modules, allowed


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(path: Path, known: set[str]) -> set[str]:
    """The ``sb3_cfp`` modules a file imports anywhere (``from sb3_cfp import x`` counts as ``sb3_cfp.x`` when x is
    a module, else as the package itself)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.split(".")[0] == "sb3_cfp")
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "sb3_cfp":
            for alias in node.names:
                candidate = f"{node.module}.{alias.name}"
                found.add(candidate if candidate in known else node.module)
    return found


def room_of(module: str, modules: dict[str, list[str]]) -> str | None:
    best: tuple[int, str] | None = None
    for room, prefixes in modules.items():
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + "."):
                if best is None or len(prefix) > best[0]:
                    best = (len(prefix), room)
    return None if best is None else best[1]


def violations(edges: dict[str, set[str]], modules: dict[str, list[str]], allowed: dict[str, set[str]]) -> list[str]:
    """Every import edge that the rule table forbids, and every module that belongs to no room."""
    found: list[str] = []
    for source, targets in sorted(edges.items()):
        room = room_of(source, modules)
        if room is None:
            found.append(f"{source}: in no room of docs/architecture.md")
            continue
        for target in sorted(targets):
            target_room = room_of(target, modules)
            if target_room == room:
                continue
            ok = target_room in allowed[room] or any(
                target == a or target.startswith(a + ".") for a in allowed[room] if "." in a
            )
            if not ok:
                found.append(f"{source} ({room}) imports {target} ({target_room})")
    return found


def package_edges() -> dict[str, set[str]]:
    files = sorted(PACKAGE.rglob("*.py"))
    known = {module_name(f) for f in files}
    return {module_name(f): imported_modules(f, known) for f in files}


def import_cycle(edges: dict[str, set[str]]) -> list[str]:
    """One cycle of the import graph (``[a, b, ..., a]``), or ``[]`` when it has none."""
    try:
        graphlib.TopologicalSorter({source: targets & edges.keys() for source, targets in edges.items()}).prepare()
    except graphlib.CycleError as error:
        return list(error.args[1])
    return []


def test_rule_table_is_read() -> None:
    modules, allowed = read_rules(RULES_DOC.read_text())
    assert {"datasets", "sources", "common", "algorithms", "registry", "zoo", "toy"} <= set(modules)
    assert allowed["datasets"] == set() and allowed["common"] == {"datasets", "sb3_cfp.version"}


def test_import_graph_follows_the_layers() -> None:
    modules, allowed = read_rules(RULES_DOC.read_text())
    edges = package_edges()
    assert len(edges) > 40  # the whole package was read
    assert not violations(edges, modules, allowed), "\n".join(violations(edges, modules, allowed))


@pytest.mark.parametrize(
    ("source", "target"),
    [
        ("sb3_cfp.common.base", "sb3_cfp.sources.ogbench.load"),  # common never imports a source
        ("sb3_cfp.datasets.core", "sb3_cfp.common.networks"),  # the data layer imports nothing above it
        ("sb3_cfp.sources.ogbench.env", "sb3_cfp.fql.fql"),
        ("sb3_cfp.toy.experiment", "sb3_cfp.common.base"),  # toy may use the flow maths only
        ("sb3_cfp.toy.networks", "sb3_cfp.common.validation"),  # validation imports the buffer, hence SB3
        ("sb3_cfp.fql.fql", "sb3_cfp.zoo.tables"),
    ],
)
def test_checker_reports_upward_imports(source: str, target: str) -> None:
    modules, allowed = read_rules(RULES_DOC.read_text())
    assert violations({source: {target}}, modules, allowed)


def test_lazy_imports_are_seen(tmp_path: Path) -> None:
    code = "def f():\n    from sb3_cfp.sources.ogbench import load\n    import sb3_cfp.zoo.tables\n"
    path = tmp_path / "m.py"
    path.write_text(code)
    assert imported_modules(path, {"sb3_cfp.sources.ogbench.load"}) == {
        "sb3_cfp.sources.ogbench.load",
        "sb3_cfp.zoo.tables",
    }


def test_import_graph_has_no_cycle() -> None:
    """No module imports, directly or through others, a module that imports it back: not inside a room (the rule
    table allows those edges) and not across rooms. Lazy and ``TYPE_CHECKING`` imports count, since they only hide
    a cycle."""
    edges = package_edges()
    cycle = import_cycle(edges)
    assert not cycle, " -> ".join(cycle)


@pytest.mark.parametrize(
    "edges",
    [
        {"sb3_cfp.a": {"sb3_cfp.b"}, "sb3_cfp.b": {"sb3_cfp.a"}},
        {"sb3_cfp.a": {"sb3_cfp.b"}, "sb3_cfp.b": {"sb3_cfp.c"}, "sb3_cfp.c": {"sb3_cfp.a", "sb3_cfp.d"}},
    ],
)
def test_cycle_checker_finds_cycles(edges: dict[str, set[str]]) -> None:
    cycle = import_cycle(edges)
    assert cycle[0] == cycle[-1] and set(cycle) <= set(edges)
    assert not import_cycle({"sb3_cfp.a": {"sb3_cfp.b"}, "sb3_cfp.b": {"numpy"}})


def test_toy_does_not_load_stable_baselines3() -> None:
    """Every module of the toy imports, in a fresh interpreter, without Stable-Baselines3 (gymnasium is loaded by
    ``import sb3_cfp`` itself, which registers the sources' env ids)."""
    toy = sorted(module_name(f) for f in (PACKAGE / "toy").glob("*.py"))
    imports = "".join(f"import {module}\n" for module in toy)
    code = f"{imports}import sys\nprint('stable_baselines3' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False", "importing the toy loads stable_baselines3"
