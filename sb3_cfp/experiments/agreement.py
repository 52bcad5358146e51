"""Does the critic-mismatch verdict predict the study? Per seed, the verdict of ``python -m sb3_cfp.diagnostics
critic-mismatch`` on an O2O model before fine-tuning (its ``critic_mismatch.json``, read as a record: nothing of the
diagnostics package is imported) set against whether CFP ended above O2O on that seed in the study's results
(``docs/diagnostics.md``, "Putting the verdict to the test").

A verdict that says the kept critic is the worse start (``reset_critic``, or ``critic_mismatched`` without a
reference critic) predicts that CFP ends above O2O; one that says it is the better start (``keep_critic``,
``critic_calibrated``) predicts that it does not. ``inconclusive`` predicts nothing: such seeds are listed and left
out of the rate. The agreement rate is the share of the decided seeds on which the prediction came true, with an
exact (Clopper-Pearson) binomial interval, since a handful of seeds is all a study has.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

PREDICTS_CFP_ABOVE: dict[str, bool] = {
    "reset_critic": True,
    "critic_mismatched": True,
    "keep_critic": False,
    "critic_calibrated": False,
}
"""What each decided verdict predicts: True for "CFP ends above O2O"."""

UNDECIDED = "inconclusive"


def read_verdicts(paths: Sequence[str | Path]) -> dict[int, str]:
    """The verdict of each ``critic_mismatch.json``, by the seed its settings name.

    :param paths: the files, or folders holding one ``critic_mismatch.json`` each (searched recursively)
    :raises ValueError: for a missing or unreadable file, a record without a verdict, an unknown verdict, or two
        records of one seed
    """
    files: list[Path] = []
    for path in map(Path, paths):
        if path.is_dir():
            found = sorted(path.rglob("critic_mismatch.json"))
            if not found:
                raise ValueError(f"{str(path)!r} holds no critic_mismatch.json")
            files += found
        elif path.is_file():
            files.append(path)
        else:
            raise ValueError(f"{str(path)!r} does not exist")
    verdicts: dict[int, str] = {}
    for file in files:
        try:
            record = json.loads(file.read_text())
            seed = int(record["settings"]["seed"])
            verdict = str(record["recommendation"]["verdict"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{file}: not a critic-mismatch record ({type(exc).__name__}: {exc})") from exc
        if verdict not in PREDICTS_CFP_ABOVE and verdict != UNDECIDED:
            raise ValueError(f"{file}: unknown verdict {verdict!r}")
        if seed in verdicts:
            raise ValueError(f"two critic-mismatch records of seed {seed} (the second: {file})")
        verdicts[seed] = verdict
    return verdicts


def clopper_pearson(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact binomial interval of a rate.

    :param successes: seeds on which the prediction came true
    :param trials: decided seeds (> 0)
    :param confidence: the interval's level
    """
    from scipy.stats import binomtest

    ci = binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


@dataclasses.dataclass(frozen=True)
class SeedRow:
    """One seed: the verdict, the two final successes, what was predicted and what happened.

    :param seed: the seed
    :param verdict: the diagnostic's verdict on that seed's O2O model
    :param o2o: O2O's final success rate
    :param cfp: CFP's final success rate
    :param predicted: the verdict's prediction of "CFP above O2O" (None: inconclusive)
    :param observed: whether CFP ended strictly above O2O (a tie is not above)
    """

    seed: int
    verdict: str
    o2o: float
    cfp: float
    predicted: bool | None
    observed: bool

    @property
    def agrees(self) -> bool | None:
        """Whether the prediction came true (None: no prediction)."""
        return None if self.predicted is None else self.predicted == self.observed


def agreement(
    verdicts: Mapping[int, str], o2o: Mapping[int, float], cfp: Mapping[int, float], confidence: float = 0.95
) -> dict[str, Any]:
    """Set each seed's verdict against its outcome.

    :param verdicts: seed -> verdict (:func:`read_verdicts`)
    :param o2o: seed -> O2O's final success rate
    :param cfp: seed -> CFP's final success rate
    :param confidence: the interval's level
    :return: ``rows`` (per seed), ``decided``, ``agree``, ``rate`` and ``ci`` (None when no seed is decided),
        ``inconclusive`` (seeds), and ``unmatched`` (seeds with a verdict but no finished run of both, or the reverse)
    :raises ValueError: if no seed has a verdict and both runs
    """
    seeds = sorted(set(verdicts) & set(o2o) & set(cfp))
    if not seeds:
        raise ValueError(
            f"no seed has a verdict and a finished run of both methods (verdicts: {sorted(verdicts)}, O2O runs: "
            f"{sorted(o2o)}, CFP runs: {sorted(cfp)})"
        )
    rows = [
        SeedRow(s, verdicts[s], float(o2o[s]), float(cfp[s]), PREDICTS_CFP_ABOVE.get(verdicts[s]), cfp[s] > o2o[s])
        for s in seeds
    ]
    decided = [r for r in rows if r.predicted is not None]
    agree = sum(bool(r.agrees) for r in decided)
    return {
        "rows": [{**dataclasses.asdict(r), "agrees": r.agrees} for r in rows],
        "decided": len(decided),
        "agree": agree,
        "rate": agree / len(decided) if decided else None,
        "ci": list(clopper_pearson(agree, len(decided), confidence)) if decided else None,
        "confidence": confidence,
        "inconclusive": [r.seed for r in rows if r.predicted is None],
        "unmatched": sorted((set(verdicts) | set(o2o) | set(cfp)) - set(seeds)),
    }


def study_successes(results_dir: str | Path, method: str, env_id: str | None = None) -> dict[int, float]:
    """Final success rate per seed of one method of a study's results directory.

    :param results_dir: the study's results
    :param method: a method name of its report (``fql``, ``fql_cfp``, ``fql_cfp [warmup_steps=0]``)
    :param env_id: the task (default: the only one)
    :raises ValueError: if the method has no finished run, or the task is ambiguous
    """
    from sb3_cfp.experiments.report.records import load_results

    results = load_results(results_dir)
    tasks = results.tasks()
    if env_id is None:
        if len(tasks) != 1:
            raise ValueError(f"{str(results_dir)!r} holds {len(tasks)} tasks {tasks}: name one (--env)")
        env_id = tasks[0]
    runs = results.select(method, env_id)
    if not runs:
        raise ValueError(
            f"{str(results_dir)!r} has no finished run of {method!r} on {env_id!r} (methods: {results.methods()})"
        )
    return {r.seed: r.online for r in runs}


def agreement_table(result: Mapping[str, Any]) -> str:
    """A Markdown table of :func:`agreement`, with the rate line under it."""
    lines = [
        "| seed | verdict | O2O final | CFP final | predicts CFP above | CFP above | agrees |",
        "|---:|---|---:|---:|---|---|---|",
    ]
    yes_no = {True: "yes", False: "no", None: "–"}
    for r in result["rows"]:
        lines.append(
            f"| {r['seed']} | {r['verdict']} | {r['o2o']:.0%} | {r['cfp']:.0%} | {yes_no[r['predicted']]} | "
            f"{yes_no[r['observed']]} | {yes_no[r['agrees']]} |"
        )
    if result["rate"] is None:
        lines += ["", f"No seed was decided ({len(result['inconclusive'])} inconclusive): no agreement rate."]
    else:
        low, high = result["ci"]
        level = f"{result['confidence']:.0%}"
        lines += [
            "",
            f"Agreement: {result['agree']} of {result['decided']} decided seeds, {result['rate']:.0%} "
            f"({level} Clopper-Pearson interval [{low:.0%}, {high:.0%}]); inconclusive seeds left out: "
            f"{result['inconclusive'] or 'none'}.",
        ]
    if result["unmatched"]:
        lines.append(f"Seeds without a verdict and both finished runs, left out: {result['unmatched']}.")
    return "\n".join(lines) + "\n"
