"""Sphinx configuration of the sb3-cfp documentation (``bash scripts/docs.sh`` builds it, offline)."""

from __future__ import annotations

import inspect
import os
import re
import sys
import warnings
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # document this checkout's sb3_cfp, not an installed copy

# Autodoc imports every module; keep numerics single-threaded and MuJoCo without a renderer while it does.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "disable")  # nothing renders: no GL library needed

from sb3_cfp.version import __version__  # noqa: E402

# sphinx-autodoc-typehints 3.6 calls a parser method that Sphinx 9 deprecates, once per docstring: Python warnings
# (not Sphinx's), which would drown the build log.
warnings.filterwarnings("ignore", message=r".*_RstSnippetParser\.set_application", category=DeprecationWarning)

project = "sb3-cfp"
author = "sb3-cfp contributors"
copyright = "sb3-cfp contributors"  # noqa: A001 (Sphinx's name)
version = release = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "sphinx_autodoc_typehints",
]
# No intersphinx: the build runs without network access and must not try to fetch inventories.

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]

# MyST: the guides stay plain markdown; headings get anchors so that links such as ``page.md#a-section`` resolve.
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

# Autodoc: reST ``:param:`` docstrings (no napoleon); type hints come from the signatures.
autodoc_member_order = "bysource"
autodoc_default_options = {"show-inheritance": True}
autodoc_class_signature = "mixed"
autodoc_preserve_defaults = True
# SB3's ``GymEnv`` alias names ``"VecEnv"`` as a string, which the modules of this package do not import.
autodoc_type_aliases = {"VecEnv": "stable_baselines3.common.vec_env.VecEnv"}
typehints_fully_qualified = False
always_document_param_types = False
typehints_document_rtype = True

html_theme = "furo"
html_title = f"sb3-cfp {release}"
html_static_path: list[str] = []
pygments_style = "sphinx"
pygments_dark_style = "monokai"


_PARAM_FIELD = re.compile(r"^:param (\w+):")


def _param_fields(docstring: str | None) -> dict[str, list[str]]:
    """The ``:param name:`` fields of a docstring, each with its continuation lines."""
    fields: dict[str, list[str]] = {}
    current: str | None = None
    for line in inspect.cleandoc(docstring or "").splitlines():
        match = _PARAM_FIELD.match(line)
        if match:
            current = match.group(1)
            fields[current] = [line]
        elif current is not None and line.startswith(" ") and line.strip():
            fields[current].append(line)
        else:
            current = None
    return fields


def _inherit_param_docs(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """Complete a class's parameter list with the descriptions of its sb3-cfp base classes.

    The algorithm classes document their own arguments and refer to the base class for the shared ones; on the
    algorithm pages every constructor argument is listed with its description, as in SB3's documentation.
    """
    if what != "class" or not inspect.isclass(obj):
        return
    try:
        parameters = inspect.signature(obj.__init__).parameters.values()
    except (TypeError, ValueError):
        return
    wanted = [p.name for p in parameters if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    own = {m.group(1) for m in map(_PARAM_FIELD.match, lines) if m}
    inherited: dict[str, list[str]] = {}
    for base in obj.__mro__[1:]:
        if base.__module__.startswith("sb3_cfp."):
            for field, text in _param_fields(base.__doc__).items():
                inherited.setdefault(field, text)
    extra = [line for field in wanted if field not in own and field in inherited for line in inherited[field]]
    if not extra:
        return
    last = max((i for i, line in enumerate(lines) if _PARAM_FIELD.match(line)), default=None)
    if last is None:
        lines.extend(["", *extra])
        return
    end = last + 1
    while end < len(lines) and lines[end].startswith(" ") and lines[end].strip():
        end += 1
    lines[end:end] = extra


def setup(app: Any) -> None:
    """Connect :func:`_inherit_param_docs`."""
    app.connect("autodoc-process-docstring", _inherit_param_docs, priority=400)  # before the type hints are added
