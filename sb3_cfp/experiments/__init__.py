"""Experiments: run a grid of (algorithm x task x seed x setting) locally or on Ray, and report it as the paper does.

- :func:`load_grid` reads and validates a grid file (:mod:`sb3_cfp.experiments.grid`);
- :func:`run_grid` runs it into a results directory, resumably (:mod:`sb3_cfp.experiments.runner`);
- :func:`write_report` turns a results directory into tables and plots (:mod:`sb3_cfp.experiments.report`).

The command line is ``python -m sb3_cfp.experiments run GRID.yml --out RESULTS`` and
``python -m sb3_cfp.experiments report RESULTS --out REPORT``; see ``docs/experiments.md``.
"""

from __future__ import annotations

from typing import Any

from sb3_cfp.experiments.grid import Grid, GridError, RunConfig, load_grid
from sb3_cfp.experiments.runner import GridSummary, run_grid


def write_report(results_dir: Any, out: Any, **kwargs: Any) -> Any:
    """Write the report of a results directory (see :func:`sb3_cfp.experiments.report.write_report`).

    :param results_dir: the results directory
    :param out: the report directory
    :param kwargs: forwarded
    """
    from sb3_cfp.experiments.report import write_report as _write_report

    return _write_report(results_dir, out, **kwargs)


__all__ = ["Grid", "GridError", "GridSummary", "RunConfig", "load_grid", "run_grid", "write_report"]
