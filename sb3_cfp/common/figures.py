"""How every figure of the package is saved: one resolution and one smallest font size, readable at the saved size."""

from __future__ import annotations

from pathlib import Path
from typing import Any

DPI = 150
"""Resolution of every PNG the package writes."""

MIN_FONT_PT = 10.0
"""The smallest font size of any text in a figure (matplotlib's "medium" with its default ``font.size``)."""


def save_figure(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """Save ``fig`` as ``path`` at :data:`DPI`.

    :param fig: a matplotlib figure
    :param path: the image file
    :param kwargs: more arguments of ``Figure.savefig`` (e.g. ``bbox_inches``)
    :return: the path
    """
    fig.savefig(path, dpi=DPI, **kwargs)
    return Path(path)
