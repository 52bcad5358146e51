"""The built-in default job: online fine-tuning from the offline plateau against its equal-updates control, on a
real task, from scratch, on two CPU cores.

``python -m sb3_cfp.quickstart`` (what ``bash scripts/quickstart.sh`` runs) asks the question of ``docs/results.md``
("does online fine-tuning beat spending the same updates offline?") for one seed:

1. makes the offline data if they are absent (the default, ``--preset plateau``: 25 task-directed demonstrations of
   OGBench Cube Double task 1 by the scripted oracle of the ogbench wheel, noise 0.1, synthetic and labelled so;
   ``--preset cube``: 100 of them; ``--preset lift``: 50 scripted demonstrations of robomimic's Lift task on
   robosuite, never MH);
2. with ``--control`` (the ``plateau`` preset's default) pretrains each algorithm once, to the offline plateau
   measured by the study behind the preset (150k updates of FQL_CFP's behaviour cloning), and keeps that model under
   ``--out``: a later run with the same settings reuses it and says so. Then, side by side in two worker processes,
   it fine-tunes the model online (for CFP: a fresh critic and its warm-up first) and continues the same model
   offline for as many updates as fine-tuning spends (the control);
   without ``--control`` (``cube``, ``lift``) it trains FQL (conventional O2O: actor and critic offline) and FQL_CFP
   (Critic-Free Pretraining: the BC flow actor offline, then a fresh critic with a short warm-up) on the same data,
   with the same budget and seed, one worker process each (``--workers``; :mod:`sb3_cfp.parallel`);
3. evaluates with the paper's protocol (stochastic policy, success rate over ``--eval-episodes`` episodes that
   start from the same initial states and draw the same noise at every evaluation point) after the offline phase,
   after the CFP warm-up, every ``--eval-freq`` online steps and at the end of the control, and prints each
   evaluation as it lands;
4. writes ``learning_curve.png`` (success rate with 95% Wilson intervals, the control at the end), ``summary.json``
   and, per algorithm, ``evaluations.json``, ``control.json``, ``timings.json`` and the models, and ends with a short
   summary: whether fine-tuning raised the success rate beyond the 95% intervals, measured from the end of
   pretraining (for CFP, after its warm-up, so that the warm-up's own effect is not counted as fine-tuning gain),
   and whether it beat its control (an exact McNemar test on the episodes, paired by start state).

It is a demonstration sized for a 2-core CPU (``plateau``: about 15 minutes the first time, most of it the 150k
offline updates, and about 6 minutes once the pretrained model is kept; ``cube``: about 10 minutes; ``lift``: 25-40
minutes, most of it robosuite steps), not a reproduction of the paper's numbers (those need the 1M + 1M-step runs
of ``zoo_configs/`` on a GPU); ``docs/results.md`` has the measured studies behind these settings, at 5 seeds. Each
worker uses one thread whatever the machine, so a busy core slows the job down proportionally instead of by 10x
(two multi-threaded torch processes on two cores slow each other 10-40x).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.cli import DefaultsHelpFormatter, StoreDict, add_deprecated, plain_text
from sb3_cfp.common.stats import wilson_interval
from sb3_cfp.parallel import process_pool

ARMS: tuple[str, ...] = ("fql", "fql_cfp")
"""The two algorithms compared: FQL (conventional O2O) and FQL_CFP."""

SOURCES: tuple[str, ...] = ("robomimic-scripted", "ogbench-demos", "ogbench")
"""Where the offline data come from (see :class:`Preset`)."""


@dataclasses.dataclass(frozen=True)
class Preset:
    """A task with its data and budget.

    :param env: the env id
    :param source: how the data are made: ``robomimic-scripted`` (scripted demos), ``ogbench-demos``
        (task-directed OGBench cube demos, :mod:`sb3_cfp.sources.ogbench.demos`) or ``ogbench`` (play data)
    :param episodes: episodes (demos) to generate
    :param alpha: FQL's distillation weight
    :param net_arch: hidden widths of every network
    :param batch_size: minibatch size
    :param offline_steps: offline updates
    :param warmup_steps: CFP warm-up updates
    :param online_steps: online env steps
    :param eval_every: online env steps between evaluations
    :param eval_episodes: episodes per evaluation
    :param env_kwargs: arguments of the env (e.g. its time limit)
    :param noise: oracle noise of ``ogbench-demos`` data
    :param arms: the algorithms run (RL Zoo keys)
    :param control: pretrain once, then fine-tune online and run the equal-updates control from the same model
    :param compile_update: compile the whole update (:class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm`)
    """

    env: str
    source: str
    episodes: int
    alpha: float
    net_arch: tuple[int, ...]
    batch_size: int
    offline_steps: int
    warmup_steps: int
    online_steps: int
    eval_every: int
    eval_episodes: int
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    noise: float = 0.1
    arms: tuple[str, ...] = ARMS
    control: bool = False
    compile_update: bool = False


_CUBE = Preset(
    env="cube-double-play-singletask-task1-v0",
    source="ogbench-demos",
    episodes=100,
    alpha=300.0,
    net_arch=(128, 128),
    batch_size=128,
    offline_steps=5_000,
    warmup_steps=2_000,
    online_steps=10_000,
    eval_every=5_000,
    eval_episodes=50,
    env_kwargs={"max_episode_steps": 200},
    noise=0.1,
)
"""100 demonstrations, 5k offline updates, FQL and FQL_CFP side by side: the first Cube Double study's settings."""

PRESETS: dict[str, Preset] = {
    "plateau": dataclasses.replace(
        _CUBE,
        episodes=25,
        offline_steps=150_000,
        online_steps=20_000,
        arms=("fql_cfp",),
        control=True,
        compile_update=True,
    ),
    "lift": Preset(
        env="lift-mh-low_dim",
        source="robomimic-scripted",
        episodes=50,
        alpha=1000.0,
        net_arch=(128, 128),
        batch_size=128,
        offline_steps=10_000,
        warmup_steps=2_000,
        online_steps=20_000,
        eval_every=10_000,
        eval_episodes=50,
    ),
    "cube": _CUBE,
}
"""The job's settings, chosen by measurement (``docs/results.md``: ``plateau`` is one seed of the study from the
offline plateau on 25 demonstrations, ``cube`` and ``lift`` the earlier Cube Double and Lift studies)."""

DEFAULT_PRESET = "plateau"
"""What ``bash scripts/quickstart.sh`` runs: the one study in ``docs/results.md`` that starts from a measured
offline plateau, where fine-tuning beat its equal-updates control at 5 seeds. Only its CFP arm fits the job's budget:
FQL's 150k offline updates of actor and critic take about twice as long (``--algo fql fql_cfp`` runs both)."""


def ensure_data(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """Generate the offline data if they are absent; return the ``dataset`` and ``dataset_kwargs`` to train on."""
    data_dir = Path(args.data_dir)
    if args.source == "robomimic-scripted":
        path = data_dir / f"lift_scripted_{args.episodes}_seed{args.seed}.hdf5"
        if path.is_file():
            print(f"[data] using {path}")
        else:
            from sb3_cfp.sources.robomimic.generate import generate_scripted_demos

            print(f"[data] generating {args.episodes} scripted Lift demos into {path} (synthetic, not MH)")
            result = generate_scripted_demos("lift", args.episodes, path, seed=args.seed)
            print(f"[data] {result.written} demos ({result.successes}/{result.attempted} scripted successes) in "
                  f"{result.seconds:.0f} s")  # fmt: skip
        return str(path), {}
    if args.source == "ogbench-demos":
        from sb3_cfp.sources.ogbench.demos import generate_task_demos
        from sb3_cfp.sources.ogbench.load import count_shards

        folder = data_dir / f"{args.env}-demos{args.episodes}-noise{args.noise:g}-seed{args.seed}"
        try:
            count_shards(args.env, dataset_dir=folder)
            print(f"[data] using the demonstrations in {folder}")
        except FileNotFoundError:
            print(f"[data] generating {args.episodes} task-directed demos of {args.env} into {folder} (synthetic, "
                  f"oracle noise {args.noise:g})")  # fmt: skip
            result = generate_task_demos(args.env, folder, args.episodes, noise=args.noise, seed=args.seed)
            print(f"[data] {result.num_train_successes}/{result.num_train_episodes} demos solved the task, "
                  f"{result.num_rows} rows in {result.seconds:.0f} s")  # fmt: skip
        return args.env, {"dataset_dir": str(folder)}
    if args.source == "ogbench":
        from sb3_cfp.sources.ogbench.facts import domain_of
        from sb3_cfp.sources.ogbench.generate import generate_play_dataset
        from sb3_cfp.sources.ogbench.load import count_shards

        try:
            count_shards(args.env, dataset_dir=data_dir)
            print(f"[data] using the OGBench files in {data_dir}")
        except FileNotFoundError:
            print(f"[data] generating {args.episodes} {domain_of(args.env)} play episodes into {data_dir}")
            generate_play_dataset(domain_of(args.env), out_dir=data_dir, num_episodes=args.episodes, seed=args.seed)
        return args.env, {"dataset_dir": str(data_dir)}
    raise ValueError(f"unknown data source {args.source!r}; expected one of {SOURCES}")


def describe_data(source: str, episodes: int, noise: float) -> str:
    """What the offline data are, for the curve's title: the data the job trained on, not the dataset that the env
    id names.

    :param source: ``robomimic-scripted``, ``ogbench-demos`` or ``ogbench`` (see :class:`Preset`)
    :param episodes: episodes (demos) generated
    :param noise: oracle noise of ``ogbench-demos``
    """
    descriptions = {
        "robomimic-scripted": f"{episodes} scripted demos (synthetic, not MH)",
        "ogbench-demos": f"{episodes} task-directed demos (scripted oracle, noise {noise:g}; synthetic)",
        "ogbench": "OGBench play data",
    }
    if source not in descriptions:
        raise ValueError(f"unknown data source {source!r}; expected one of {SOURCES}")
    return descriptions[source]


def build_model(algo: str, settings: dict[str, Any]) -> Any:
    """The model of one arm, from the job's settings (seeded: the same settings give the same initial weights).

    :param algo: ``fql`` or ``fql_cfp`` (or ``qcfql`` / ``qcfql_cfp``)
    :param settings: the job's settings (see :func:`main`)
    """
    import gymnasium as gym

    from sb3_cfp import registry

    kwargs: dict[str, Any] = dict(
        dataset=settings["dataset"],
        dataset_kwargs=settings["dataset_kwargs"],
        offline_steps=settings["offline_steps"],
        alpha=settings["alpha"],
        batch_size=settings["batch_size"],
        policy_kwargs=dict(net_arch=list(settings["net_arch"]), n_critics=2),
        phase_log_interval=max(1, settings["offline_steps"] // 10),
        seed=settings["seed"],
        compile_update=settings.get("compile_update", False),
    )
    cls = registry.algorithm_class(algo)
    if cls.paradigm == "cfp":
        kwargs["warmup_steps"] = settings["warmup_steps"]
    return cls("MlpPolicy", gym.make(settings["env"], **settings["env_kwargs"]), **kwargs)


def _single_threaded() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import torch as th

    th.set_num_threads(1)


def _evaluation(settings: dict[str, Any], log_path: Path | None) -> Any:
    """The job's evaluation callback: the same episodes (start states and noise) at every point of every arm."""
    import gymnasium as gym

    from sb3_cfp.common.callbacks import PhaseEvalCallback

    return PhaseEvalCallback(
        gym.make(settings["env"], **settings["env_kwargs"]),
        n_eval_episodes=settings["eval_episodes"],
        eval_freq=settings["eval_every"],
        log_path=log_path,
        eval_seed=10_000 + settings["seed"],
    )


def _timings(folder: Path, clock: dict[str, float]) -> Any:
    """A callback that notes the wall time at each phase end and writes ``status.json`` for the parent's progress."""
    from sb3_cfp.common.callbacks import PhaseCallback

    class Timings(PhaseCallback):
        def _on_phase_end(self, phase: str) -> bool:
            clock[phase] = time.time()
            return True

        def _on_update(self) -> bool:
            if self.model._n_updates % 500 == 0:
                status = {"phase": str(self.model.phase), "updates": self.model._n_updates, "steps": self.num_timesteps}
                (folder / "status.json").write_text(json.dumps(status))
            return True

    return Timings()


def _write_timings(folder: Path, name: str, clock: dict[str, float], updates: int, status_dir: Path) -> None:
    """Write the phases' wall times; the worker is done, so its status file in ``status_dir`` (read for progress)
    goes."""
    marks = ["start", *(p for p in ("offline", "warmup") if p in clock), "end"]
    phases = {f"{a}->{b}": clock[b] - clock[a] for a, b in zip(marks, marks[1:])}
    (folder / name).write_text(json.dumps({"seconds": phases, "total_s": clock["end"] - clock["start"],
                                           "updates": updates}))  # fmt: skip
    (status_dir / "status.json").unlink(missing_ok=True)


def run_arm(algo: str, settings: dict[str, Any], out: str) -> None:
    """One worker: train ``algo`` through its phases with evaluations; write its records into ``out/algo``."""
    _single_threaded()
    folder = Path(out) / algo
    folder.mkdir(parents=True, exist_ok=True)
    model = build_model(algo, settings)
    evaluation = _evaluation(settings, folder / "evaluations.json")
    clock = {"start": time.time()}
    model.learn(settings["online_steps"], callback=[_timings(folder, clock), evaluation])
    clock["end"] = time.time()
    model.save(folder / "model.zip")
    _write_timings(folder, "timings.json", clock, model._n_updates, folder)


PRETRAINING_SETTINGS: tuple[str, ...] = (
    "env", "env_kwargs", "dataset", "dataset_kwargs", "offline_steps", "alpha", "net_arch", "batch_size", "seed",
    "compile_update",
)  # fmt: skip
"""The settings a pretrained model depends on (the online budget and the evaluations do not change it)."""


def pretrained_dir(out: Path, algo: str, settings: dict[str, Any]) -> Path:
    """Where the job keeps ``algo``'s pretrained model for these settings: ``out/algo/pretrained/<key>``, the key a
    hash of :data:`PRETRAINING_SETTINGS`, so that other settings never overwrite a kept model.

    :param out: the job's output folder
    :param algo: the arm's RL Zoo key
    :param settings: the job's settings (see :func:`main`)
    """
    import hashlib

    wanted = {"algo": algo, **{k: settings.get(k) for k in PRETRAINING_SETTINGS}}
    key = hashlib.sha256(json.dumps(wanted, sort_keys=True, default=list).encode()).hexdigest()[:16]
    return Path(out) / algo / "pretrained" / key


def pretrain_arm(algo: str, settings: dict[str, Any], out: str) -> dict[str, Any]:
    """One worker: the offline phase of ``algo``, saved with its settings (``pretrained.json``, written last: a
    folder without it is an unfinished phase and is trained again); an earlier run's finished phase is reused.

    :return: ``{"folder": ..., "reused": bool, "wall_s": ...}``
    """
    folder = pretrained_dir(Path(out), algo, settings)
    info = folder / "pretrained.json"
    if info.is_file():
        return {"folder": str(folder), "reused": True, "wall_s": json.loads(info.read_text())["wall_s"]}
    _single_threaded()
    folder.mkdir(parents=True, exist_ok=True)
    model = build_model(algo, settings)
    clock = {"start": time.time()}
    model.pretrain(callback=[_timings(folder.parent.parent, clock)])
    clock["end"] = time.time()
    partial = folder / "model.zip.partial"
    model.save(partial)
    partial.replace(folder / "model.zip")
    wall = clock["end"] - clock["start"]
    record = {"algo": algo, "settings": {k: settings.get(k) for k in PRETRAINING_SETTINGS},
              "offline_updates": int(model.offline_updates), "wall_s": wall}  # fmt: skip
    info.write_text(json.dumps(record, indent=2, default=list))
    (folder.parent.parent / "status.json").unlink(missing_ok=True)
    return {"folder": str(folder), "reused": False, "wall_s": wall}


def _load_pretrained(folder: Path, settings: dict[str, Any]) -> Any:
    import gymnasium as gym

    from sb3_cfp import load

    path = folder / "model.zip"
    try:
        return load(path, env=gym.make(settings["env"], **settings["env_kwargs"]))
    except Exception as error:  # a damaged or foreign file: name it, and how to train it again
        raise RuntimeError(f"the kept pretrained model {path} could not be loaded ({error}); delete {folder} to "
                           "pretrain it again") from error  # fmt: skip


def finetune_arm(algo: str, settings: dict[str, Any], out: str, pretrained: str) -> None:
    """One worker: evaluate the pretrained model, then fine-tune it online (CFP: its fresh critic and warm-up first);
    records in ``out/algo`` as :func:`run_arm` writes them."""
    _single_threaded()
    folder = Path(out) / algo
    model = _load_pretrained(Path(pretrained), settings)
    evaluation = _evaluation(settings, folder / "evaluations.json")
    model._ensure_logger()
    evaluation.init_callback(model)
    evaluation.evaluate("after_offline")
    clock = {"start": time.time()}
    model.learn(settings["online_steps"], callback=[_timings(folder, clock), evaluation])
    clock["end"] = time.time()
    model.save(folder / "model.zip")
    _write_timings(folder, "timings.json", clock, model._n_updates, folder)


def control_updates(algo: str, settings: dict[str, Any]) -> int:
    """Offline updates in all of ``algo``'s equal-updates control: the offline phase, plus the warm-up (CFP) and one
    update per online step that fine-tuning spends.

    :param algo: the arm's RL Zoo key
    :param settings: the job's settings
    """
    from sb3_cfp import registry

    warmup = settings["warmup_steps"] if registry.entry(algo).paradigm == "cfp" else 0
    return settings["offline_steps"] + warmup + settings["online_steps"]


def control_arm(algo: str, settings: dict[str, Any], out: str, pretrained: str) -> None:
    """One worker: the equal-updates control, the pretrained model continued offline for as many updates as
    fine-tuning spends (:func:`control_updates`), then one evaluation (``out/algo/control.json``)."""
    _single_threaded()
    folder = Path(out) / algo
    model = _load_pretrained(Path(pretrained), settings)
    model.extend_offline(control_updates(algo, settings))
    (folder / "control").mkdir(parents=True, exist_ok=True)
    clock = {"start": time.time()}
    model.pretrain(callback=[_timings(folder / "control", clock)])
    clock["end"] = time.time()
    evaluation = _evaluation(settings, folder / "control.json")
    model._ensure_logger()
    evaluation.init_callback(model)
    evaluation.evaluate("control")
    _write_timings(folder, "control_timings.json", clock, model._n_updates, folder / "control")


def _records(out: Path, algo: str, name: str = "evaluations.json") -> list[dict[str, Any]]:
    path = out / algo / name
    try:
        return json.loads(path.read_text()) if path.is_file() else []
    except json.JSONDecodeError:  # a file being replaced right now
        return []


def _describe(record: dict[str, Any]) -> str:
    k, n = int(sum(record["successes"])), len(record["successes"])
    low, high = wilson_interval(k, n)
    return f"{k}/{n} = {k / max(n, 1):.2f} [95% CI {low:.2f}, {high:.2f}]"


def pretrained_label(algo: str) -> str:
    """The evaluation after which an arm's pretraining is over: ``after_warmup`` for CFP, ``after_offline`` for O2O.

    CFP's warm-up is part of its pretraining (a fresh critic trained on the offline data), so its fine-tuning gain is
    measured from after the warm-up; counting from after the offline phase would add the warm-up's own effect.

    :param algo: the arm's RL Zoo key
    """
    from sb3_cfp import registry

    return "after_warmup" if registry.entry(algo).paradigm == "cfp" else "after_offline"


def curve_records(algo: str, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The evaluations on an arm's learning curve: from its end of pretraining (online step 0) on.

    A CFP arm's ``after_offline`` point is drawn apart (hollow marker): its step-0 point is after the warm-up.

    :param algo: the arm's RL Zoo key
    :param records: the arm's evaluations, in order
    """
    if pretrained_label(algo) == "after_offline":
        return list(records)
    return [r for r in records if r["label"] != "after_offline"]


def _counts(record: dict[str, Any]) -> dict[str, Any]:
    k, n = int(sum(record["successes"])), len(record["successes"])
    return {"successes": k, "episodes": n, "rate": k / n, "ci95": wilson_interval(k, n)}


def summarise(out: Path, arms: tuple[str, ...]) -> dict[str, Any]:
    """Per arm: the success at the end of pretraining (:func:`pretrained_label`: after the warm-up for CFP) and at
    the end of fine-tuning, with Wilson CIs, and whether the final one is above the first beyond both intervals;
    where the arm ran its equal-updates control (``control.json``), the control's success and fine-tuned - control
    on the same episodes (:func:`~sb3_cfp.common.stats.paired_episodes_test`).

    :param out: the job's output folder
    :param arms: the arms' RL Zoo keys
    """
    from sb3_cfp.common.stats import paired_episodes_test

    summary: dict[str, Any] = {}
    for algo in arms:
        records = _records(out, algo)
        label = pretrained_label(algo)
        first = next((r for r in records if r["label"] == label), None)
        if first is None:
            continue
        start, final = _counts(first), _counts(records[-1])
        summary[algo] = {
            "after_pretraining": {**start, "label": label},
            "final": {**final, "online_steps": records[-1]["num_timesteps"]},
            "improved_beyond_ci": final["ci95"][0] > start["ci95"][1],
            "evaluations": [
                {"label": r["label"], "online_steps": r["num_timesteps"], "successes": int(sum(r["successes"])),
                 "episodes": len(r["successes"])}
                for r in records
            ],
        }  # fmt: skip
        control = _records(out, algo, "control.json")
        if control:
            test = paired_episodes_test(records[-1]["successes"], control[-1]["successes"])
            summary[algo]["control"] = {**_counts(control[-1]), "offline_updates": control[-1]["offline_updates"]}
            summary[algo]["fine_tuned_minus_control"] = {
                "successes": final["successes"] - summary[algo]["control"]["successes"],
                "fine_tuned_only": test["first_only"], "control_only": test["second_only"], "p_value": test["p_value"],
                "beat_control": final["successes"] > summary[algo]["control"]["successes"] and test["p_value"] < 0.05,
            }  # fmt: skip
    return summary


def plot(out: Path, arms: tuple[str, ...], title: str) -> Path:
    """Success rate vs online env steps, 95% Wilson bands; hollow markers: right after the offline phase."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_cfp.common.figures import save_figure

    colors = {"fql": "#d95f02", "fql_cfp": "#1b9e77"}
    names = {"fql": "FQL (O2O)", "fql_cfp": "FQL_CFP (CFP)"}
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for algo in arms:
        records = _records(out, algo)
        if not records:
            continue
        curve = curve_records(algo, records)
        offline = [r for r in records if r not in curve]
        steps = np.array([r["num_timesteps"] for r in curve], dtype=float)
        rates = np.array([np.mean(r["successes"]) for r in curve])
        cis = np.array([wilson_interval(int(sum(r["successes"])), len(r["successes"])) for r in curve])
        ax.plot(steps, rates, marker="o", color=colors.get(algo), label=names.get(algo, algo))
        ax.fill_between(steps, cis[:, 0], cis[:, 1], color=colors.get(algo), alpha=0.18)
        for r in offline:
            ax.plot([0], [np.mean(r["successes"])], marker="o", markerfacecolor="none", markersize=9,
                    color=colors.get(algo), linestyle="none", label=f"{names.get(algo, algo)}: after offline, "
                    "before the warm-up")  # fmt: skip
        for r in _records(out, algo, "control.json"):
            k, n = int(sum(r["successes"])), len(r["successes"])
            low, high = wilson_interval(k, n)
            beside = steps[-1] * 1.02 + 1  # beside the final point, so that neither interval hides the other
            ax.errorbar([beside], [k / n], yerr=[[k / n - low], [high - k / n]], marker="s", markersize=8,
                        capsize=4, color=colors.get(algo), markerfacecolor="white", linestyle="none",
                        label=f"{names.get(algo, algo)}: control, {r['offline_updates']} offline updates")  # fmt: skip
    ax.set_xlabel("online environment steps (0: after offline pretraining; CFP: after its warm-up)")
    ax.set_ylabel("success rate (95% Wilson CI)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    path = out / "learning_curve.png"
    save_figure(fig, path)
    plt.close(fig)
    return path


def _preset_defaults(field: str) -> str:
    """``cube: 5000, lift: 10000``: a setting's value in each preset, for ``--help``."""
    return ", ".join(f"{name}: {_shown(getattr(preset, field))}" for name, preset in sorted(PRESETS.items()))


def _shown(value: Any) -> str:
    if isinstance(value, dict):
        return " ".join(f"{k}:{v}" for k, v in value.items()) or "none"
    if isinstance(value, tuple):
        return " ".join(map(str, value))
    return str(value)


def build_parser() -> argparse.ArgumentParser:
    """The job's argument parser: RL Zoo's names where RL Zoo has the setting (``-n``, ``--eval-freq``,
    ``--eval-episodes``, ``--algo``, ``--env-kwargs key:value``, ``--seed``), the old names as deprecated aliases."""
    parser = argparse.ArgumentParser(
        prog="sb3-cfp-quickstart", description=plain_text(__doc__), formatter_class=DefaultsHelpFormatter
    )
    parser.add_argument("--preset", default=DEFAULT_PRESET, choices=sorted(PRESETS), help="task, data and budget")

    def per_preset(*names: str, dest: str, text: str, old: str | None = None, **kwargs: Any) -> None:
        help_text = f"{text} (default: the preset's; {_preset_defaults(dest)})"
        action = parser.add_argument(*names, dest=dest, default=None, help=help_text, **kwargs)
        if old is not None:
            add_deprecated(parser, old, action)

    per_preset("--env", dest="env", text="env id")
    per_preset("--source", dest="source", text="how the data are made", choices=list(SOURCES))
    parser.add_argument("--data-dir", type=Path, default=Path("data/quickstart"), help="where the data are kept")
    per_preset("--num-episodes", dest="episodes", text="episodes (demos) to generate", old="--episodes", type=int,
               metavar="N")  # fmt: skip
    per_preset("--offline-steps", dest="offline_steps", text="offline updates", type=int, metavar="N")
    per_preset("--warmup-steps", dest="warmup_steps", text="CFP warm-up updates", type=int, metavar="N")
    per_preset("-n", "--n-timesteps", dest="online_steps", text="online env steps", old="--online-steps", type=int,
               metavar="N")  # fmt: skip
    per_preset("--eval-freq", dest="eval_every", text="online env steps between evaluations", old="--eval-every",
               type=int, metavar="N")  # fmt: skip
    per_preset("--eval-episodes", dest="eval_episodes", text="episodes per evaluation", type=int, metavar="N")
    per_preset("--batch-size", dest="batch_size", text="minibatch size", type=int, metavar="N")
    per_preset("--alpha", dest="alpha", text="FQL's distillation weight", type=float)
    per_preset("--net-arch", dest="net_arch", text="hidden widths", type=int, nargs="+", metavar="WIDTH")
    per_preset("--noise", dest="noise", text="oracle noise of ogbench-demos data", type=float)
    per_preset("--env-kwargs", dest="env_kwargs", text="env arguments, as RL Zoo's", nargs="+", action=StoreDict,
               metavar="KEY:VALUE")  # fmt: skip
    algos = ["fql", "fql_cfp", "qcfql", "qcfql_cfp"]
    arms = parser.add_argument("--algo", dest="arms", nargs="+", default=None, choices=algos, metavar="ALGO",
                               help=f"the algorithms run, of {', '.join(algos)} (default: the preset's; "
                                    f"{_preset_defaults('arms')})")  # fmt: skip
    add_deprecated(parser, "--arms", arms)
    per_preset("--control", dest="control", action=argparse.BooleanOptionalAction,
               text="pretrain once, then fine-tune online and continue the same model offline for as many updates "
                    "(the equal-updates control), side by side")  # fmt: skip
    per_preset(
        "--compile-update",
        dest="compile_update",
        action=argparse.BooleanOptionalAction,
        text="compile the whole update (pays at 150k updates, not at a few thousand)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the data, the models and the evaluations")
    workers = parser.add_argument("--workers", type=int, default=len(ARMS), metavar="N",
                                  help="algorithms trained at once, one single-threaded process each")  # fmt: skip
    add_deprecated(parser, "--sequential", workers, nargs=0, const=1)
    parser.add_argument("--out", type=Path, default=Path("results/quickstart"), help="output folder")
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the job (see the module docstring); return the summary.

    :param argv: command-line arguments (default: ``sys.argv[1:]``)
    """
    args = build_parser().parse_args(argv)
    # Nothing in this job renders: MuJoCo then needs no GL library (libEGL) and probes no display (GLFW warns).
    os.environ.setdefault("MUJOCO_GL", "disable")
    preset = PRESETS[args.preset]
    for field in dataclasses.fields(Preset):
        if getattr(args, field.name, None) is None:
            setattr(args, field.name, getattr(preset, field.name))
    start = time.time()
    args.out.mkdir(parents=True, exist_ok=True)
    dataset, dataset_kwargs = ensure_data(args)
    print(f"[data] ready after {time.time() - start:.0f} s")
    settings = {
        "env": args.env, "env_kwargs": args.env_kwargs, "dataset": dataset, "dataset_kwargs": dataset_kwargs,
        "offline_steps": args.offline_steps, "warmup_steps": args.warmup_steps, "online_steps": args.online_steps,
        "eval_every": args.eval_every, "eval_episodes": args.eval_episodes, "alpha": args.alpha,
        "net_arch": tuple(args.net_arch), "batch_size": args.batch_size, "seed": args.seed,
        "compile_update": bool(args.compile_update),
    }  # fmt: skip
    arms = tuple(args.arms)
    at_once = "one after the other" if args.workers == 1 else f"{args.workers} at once, one thread each"
    if args.control:
        at_once = f"pretrained once, then fine-tuning and its equal-updates control {at_once}"
    print(
        f"[train] {' and '.join(arms)} on {args.env}: {args.offline_steps} offline updates, {args.warmup_steps} "
        f"warm-up updates (CFP), {args.online_steps} online steps; {args.eval_episodes} evaluation episodes per "
        f"point; {at_once}"
    )
    progress = _Progress(args.out, arms, start)
    with process_pool(args.workers) as pool:  # single-threaded worker processes, ended with this one
        if not args.control:
            progress.wait({pool.submit(run_arm, algo, settings, str(args.out)): algo for algo in arms})
        else:
            pretrained = progress.wait(
                {pool.submit(pretrain_arm, algo, settings, str(args.out)): f"{algo} pretraining" for algo in arms}
            )
            tasks = {}
            for algo in arms:
                kept = pretrained[f"{algo} pretraining"]
                how = "kept from an earlier run with these settings" if kept["reused"] else "trained now"
                print(f"[pretrained] {algo}: {args.offline_steps} offline updates {how} ({kept['wall_s']:.0f} s), "
                      f"in {kept['folder']}; fine-tuning it online and, side by side, the control: the same model "
                      f"continued to {control_updates(algo, settings)} offline updates", flush=True)  # fmt: skip
                tasks[pool.submit(finetune_arm, algo, settings, str(args.out), kept["folder"])] = f"{algo} fine-tuning"
                tasks[pool.submit(control_arm, algo, settings, str(args.out), kept["folder"])] = f"{algo} control"
            progress.wait(tasks)
    summary = summarise(args.out, arms)
    data = describe_data(args.source, args.episodes, args.noise)
    curve = plot(args.out, arms, f"{' vs '.join(arms)} on {args.env}\nfrom {data}")
    record = {"settings": settings, "arms": summary, "wall_time_s": time.time() - start}
    (args.out / "summary.json").write_text(json.dumps(record, indent=2))
    print(f"\n[done] {time.time() - start:.0f} s; outputs in {args.out} (learning_curve.png, summary.json)")
    for algo, row in summary.items():
        a, f = row["after_pretraining"], row["final"]
        verdict = (
            "rose beyond the 95% intervals" if row["improved_beyond_ci"] else "did not rise beyond the 95% intervals"
        )
        before, after = f"{a['successes']}/{a['episodes']} {_ci(a['ci95'])}", f"{f['successes']}/{f['episodes']}"
        where = "after the warm-up" if a["label"] == "after_warmup" else "after pretraining"
        print(f"  {algo:<8} {where} {before} -> after {f['online_steps']} online steps {after} "
              f"{_ci(f['ci95'])}: {verdict}")  # fmt: skip
        if "control" in row:
            c, d = row["control"], row["fine_tuned_minus_control"]
            outcome = "beat its control" if d["beat_control"] else "did not beat its control"
            print(f"  {'':<8} control ({c['offline_updates']} offline updates, no online data) {c['successes']}/"
                  f"{c['episodes']} {_ci(c['ci95'])}: fine-tuned - control {d['successes']:+d} episodes "
                  f"({d['fine_tuned_only']} solved only fine-tuned, {d['control_only']} only by the control; exact "
                  f"McNemar p = {d['p_value']:.3f}): fine-tuning {outcome}")  # fmt: skip
    print(f"  curve: {curve}")
    if not args.control:
        print("  A rise during fine-tuning can come from the online data or from the extra updates alone: --control "
              "(the plateau preset) runs the control, the same updates on the offline data only.")  # fmt: skip
    print("  One seed; docs/results.md has the studies behind the presets at 5 seeds.")
    return summary


RECORD_FILES: tuple[str, ...] = ("evaluations.json", "control.json", "timings.json", "control_timings.json",
                                 "status.json", "control/status.json")  # fmt: skip
"""An arm's records of one run, under ``out/algo`` (a new run in the same folder replaces them)."""


class _Progress:
    """Prints the workers' evaluations as they land and their phase once a minute, while waiting for their tasks."""

    def __init__(self, out: Path, arms: tuple[str, ...], start: float) -> None:
        self.out, self.arms, self.start = out, arms, start
        self.shown: dict[tuple[str, str], int] = {}
        self.last_status = 0.0
        old = [out / algo / name for algo in arms for name in RECORD_FILES if (out / algo / name).is_file()]
        if old:
            print(f"[out] replacing the records of an earlier run in {out}")
            for path in old:
                path.unlink()

    def wait(self, futures: dict[Any, str]) -> dict[str, Any]:
        """Wait for every task; return their results by name. A failed task stops the job with its name.

        :param futures: the submitted tasks and their names
        """
        running = set(futures)
        while running:
            finished, running = wait(running, timeout=2.0, return_when=FIRST_COMPLETED)
            self.print_evaluations()
            if time.time() - self.last_status > 60:
                self.last_status = time.time()
                self.print_status()
            for future in finished:
                error = future.exception()
                if error is not None:  # the other workers are stopped on the way out of the pool
                    raise RuntimeError(f"the {futures[future]} worker failed: {error!r}") from error
        return {name: future.result() for future, name in futures.items()}

    def print_evaluations(self) -> None:
        """Print the evaluations written since the last call."""
        for algo in self.arms:
            for name in ("evaluations.json", "control.json"):
                records = _records(self.out, algo, name)
                for record in records[self.shown.get((algo, name), 0) :]:
                    where = (f"after {record['offline_updates']} offline updates" if name == "control.json"
                             else f"online step {record['num_timesteps']:>6}")  # fmt: skip
                    print(f"[eval {time.time() - self.start:5.0f} s] {algo:<8} {record['label']:<14} {where}: "
                          f"success {_describe(record)}", flush=True)  # fmt: skip
                self.shown[algo, name] = len(records)

    def print_status(self) -> None:
        """Print each worker's phase and counters from the status file it writes."""
        for algo in self.arms:
            for name, who in (("status.json", algo), ("control/status.json", f"{algo} control")):
                try:
                    s = json.loads((self.out / algo / name).read_text())
                except (FileNotFoundError, json.JSONDecodeError):  # not started, or being replaced right now
                    continue
                print(f"[train {time.time() - self.start:5.0f} s] {who:<8} phase {s['phase']}, {s['updates']} "
                      f"updates, {s['steps']} online steps", flush=True)  # fmt: skip


def run_cli(argv: list[str] | None = None) -> int:
    """The ``sb3-cfp-quickstart`` console script: :func:`main`, with exit status 0 when it finishes.

    :param argv: command-line arguments (default: ``sys.argv[1:]``)
    """
    main(argv)
    return 0


def _ci(ci: tuple[float, float]) -> str:
    return f"[{ci[0]:.2f}, {ci[1]:.2f}]"


if __name__ == "__main__":
    raise SystemExit(run_cli())
