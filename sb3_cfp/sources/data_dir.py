"""Where a data source keeps its files: one rule for every source (explicit > environment variable > default)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class DataDirectory:
    """The data directory of one source.

    :param env_var: environment variable that overrides the default (e.g. ``SB3_CFP_OGBENCH_DIR``)
    :param default: default location, user-expanded (e.g. ``~/.ogbench/data``)
    """

    env_var: str
    default: str

    def resolve(self, explicit: str | os.PathLike[str] | None = None) -> Path:
        """The directory to use: ``explicit`` if given, else ``$env_var`` if set, else :attr:`default`.

        :param explicit: a directory (or file) passed by the caller, e.g. a loader's ``dataset_dir``
        """
        if explicit is not None:
            return Path(explicit).expanduser()
        return Path(os.environ.get(self.env_var) or self.default).expanduser()

    def describe(self) -> str:
        """``$ENV_VAR or default``, for error messages and docs."""
        return f"${self.env_var} or {self.default}"


def relative_path_note(path: str | os.PathLike[str]) -> str:
    """For a missing-file message: where a relative ``path`` was looked for (empty for an absolute one).

    Grid files and the quickstart name their data as ``data/...``, relative to the working directory, so the same
    command run from another directory misses them; the message then says which directory that was.

    :param path: the path that was not found
    """
    if Path(path).expanduser().is_absolute():
        return ""
    return f" ({os.fspath(path)!r} is relative: it was looked for under the working directory {os.getcwd()})"
