"""The report of a results directory: the paper-style table, rliable aggregates, curves and ablation plots.

Every number comes from the runs' ``evaluations.json`` files (only finished runs):

- a run's **offline** score is the success rate of its evaluation at the end of the offline phase, its **online**
  score that of its last evaluation (after ``n_timesteps`` online steps);
- a run's **curve** is its success rate against online env steps, starting at online step 0 with the last
  evaluation before the first online step (after the warm-up for CFP, after the offline phase for O2O);
- a **method** is an algorithm with one setting (``fql_cfp`` or ``qcfql_cfp [warmup_steps=0]``).

Uncertainty: percentile 95% confidence intervals from a bootstrap over seeds, with a fixed generator seed, so a
report is reproducible (rliable's, ``google-research/rliable``, "Deep Reinforcement Learning at the Edge of the
Statistical Precipice", arXiv:2108.13264, and :func:`scipy.stats.bootstrap`; see
:mod:`~sb3_cfp.experiments.report.stats`):

- per task: the mean over seeds and its bootstrap CI (seeds resampled within each task);
- across tasks: IQM and mean with stratified-bootstrap CIs, performance profiles, and the probability of
  improvement of each CFP variant over its O2O sibling;
- curves: the per-point mean (one task) or IQM (across tasks) with its CI band;
- the difference of a CFP variant's final success to its O2O sibling's, per task, and a comparison of two grids
  seed by seed (scipy).

Outputs: ``report.md``, ``per_task.tex``, ``aggregates.tex``, ``report.json`` (every number of the report) and PNGs.

The package, in the order the data flow:

- :mod:`~sb3_cfp.experiments.report.records`: the runs' records, read and checked;
- :mod:`~sb3_cfp.experiments.report.stats`: the bootstrap intervals;
- :mod:`~sb3_cfp.experiments.report.analysis`: every number of a report (``report.json``);
- :mod:`~sb3_cfp.experiments.report.tables` and :mod:`~sb3_cfp.experiments.report.plots`: its tables and figures;
- :mod:`~sb3_cfp.experiments.report.document`: the files of a report (:func:`write_report`);
- :mod:`~sb3_cfp.experiments.report.compare`: one grid against another, seed by seed.
"""

from sb3_cfp.experiments.report.analysis import SEED_FIELDS, analyse, cfp_pairs, common_curve, complete_tasks
from sb3_cfp.experiments.report.compare import COMPARE_FIELDS, compare_results, compare_table, compare_too_few_seeds
from sb3_cfp.experiments.report.document import write_report
from sb3_cfp.experiments.report.records import (
    MixedDataError,
    Results,
    RunRecord,
    curve_points,
    data_label,
    display_name,
    load_results,
    method_header,
    method_name,
    read_run,
    refuse_mixed_data,
)
from sb3_cfp.experiments.report.stats import (
    DEFAULT_REPS,
    DEFAULT_SEED,
    MIN_SEEDS_FOR_CI,
    bootstrap_interval,
    too_few_seeds_note,
)
from sb3_cfp.experiments.report.tables import aggregates_table, per_task_table, phase_table, return_table

__all__ = [
    "COMPARE_FIELDS",
    "DEFAULT_REPS",
    "DEFAULT_SEED",
    "MIN_SEEDS_FOR_CI",
    "SEED_FIELDS",
    "MixedDataError",
    "Results",
    "RunRecord",
    "aggregates_table",
    "analyse",
    "bootstrap_interval",
    "cfp_pairs",
    "common_curve",
    "compare_results",
    "compare_table",
    "compare_too_few_seeds",
    "complete_tasks",
    "curve_points",
    "data_label",
    "display_name",
    "load_results",
    "method_header",
    "method_name",
    "per_task_table",
    "phase_table",
    "read_run",
    "refuse_mixed_data",
    "return_table",
    "too_few_seeds_note",
    "write_report",
]
