"""The two jobs of a grid, as one worker process runs them: a shared offline phase, and one run.

- **pretrain** (one per pretraining key): build the model, run its offline phase with checkpoints, save the model
  at the end of the phase (``pretrained/<key>/model.zip``; the file holds the random state of that moment).
- **run**: load the shared pretrained model with the run's own post-offline settings (or, without reuse, build it
  and run the offline phase here) and with its saved random state, evaluate after the offline phase, run the CFP
  warm-up and evaluate again, then fine-tune online with an evaluation every ``evaluation.every`` env steps and a
  checkpoint every ``checkpoint_every`` env steps; write ``evaluations.json`` and the final model.

Restoring the random state saved at the end of the offline phase (``sb3_cfp.load`` does: torch, numpy and Python
generators and the replay buffer's sampler) makes a run that reuses a checkpoint identical, bit for bit, to one
that ran its own offline phase with the same seed: evaluations run inside
:func:`~sb3_cfp.common.checkpoints.isolated_rng`, saving and loading are exact, and the offline data are
reloaded deterministically (tested in ``tests/test_experiments_resume.py``).

For the same reason the evaluation after the offline phase is a fact of the pretrained model and the evaluation
protocol (episodes and their seeds), not of the run: the first run that evaluates a shared model writes the result
to ``pretrained/<key>/offline_evaluation_e<episodes>_s<seed>.json`` with the SHA-256 of ``model.zip``, and every
other run of that key with the same protocol (an ablation of the warm-up or of an online setting) records it,
marked ``reused_from``, instead of running the episodes again. A file whose model hash differs is ignored.

:func:`execute` never raises: a failure is recorded in the job's status file with its traceback and returned.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from sb3_cfp.parallel import SINGLE_THREAD_ENV

EVALUATIONS_FORMAT = "sb3_cfp.experiments/evaluations/1"
OFFLINE_CURVE_FORMAT = "sb3_cfp.experiments/offline_curve/1"


def single_threaded() -> None:
    """Limit this process to one torch thread and one BLAS thread (BLAS: effective if set before numpy loads)."""
    for var, value in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(var, value)
    os.environ.setdefault("MUJOCO_GL", "disable")  # jobs never render: no GL library needed, no display probed
    import torch as th

    th.set_num_threads(1)


def _note_threads(status: Any) -> None:
    """Record the thread settings the job runs with in its status file."""
    import torch as th

    status.note(torch_threads=th.get_num_threads(), **{v.lower(): os.environ.get(v) for v in SINGLE_THREAD_ENV})


def execute(job: dict[str, Any], dependency: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run one job; returns ``{"job_id", "kind", "status", "wall_s", "error"}`` and never raises.

    :param job: a job of :func:`sb3_cfp.experiments.runner.plan_jobs`
    :param dependency: the result of the job this one depends on (its pretraining), if any
    """
    single_threaded()
    start = time.perf_counter()
    result: dict[str, Any] = {"job_id": job["job_id"], "kind": job["kind"], "status": "done", "error": None}
    try:
        if dependency is not None and dependency.get("status") != "done":
            _record_dependency_failure(job, dependency)
            result.update(status="failed", error=f"pretraining {dependency.get('job_id')} failed")
        elif job["kind"] == "pretrain":
            result.update(run_pretrain(job))
        elif job["kind"] == "run":
            result.update(run_one(job))
        else:
            raise ValueError(f"unknown job kind {job['kind']!r}")
    except Exception as exc:  # recorded in the status file by the job itself; reported, never raised
        result.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    result["wall_s"] = time.perf_counter() - start
    return result


def _record_dependency_failure(job: dict[str, Any], dependency: dict[str, Any]) -> None:
    from sb3_cfp.experiments.grid import RunConfig
    from sb3_cfp.experiments.store import StatusFile

    config = RunConfig.from_dict(job["config"])
    status = StatusFile(Path(job["dir"]) / "status.json", config.config_hash, {"run_id": config.run_id})
    status.start()
    status.fail(RuntimeError(f"its pretraining {dependency.get('job_id')} failed: {dependency.get('error')}"))


# ---------------------------------------------------------------------------------------------------- provenance
def data_records(job: dict[str, Any]) -> list[dict[str, Any]]:
    """Path, size and SHA-256 of each data file the job reads (``job["data_files"]``, found by the pre-flight).

    :param job: a planned job
    """
    from sb3_cfp.datasets.provenance import file_records

    return file_records(job["data_files"])


def demos_record(job: dict[str, Any]) -> dict[str, Any] | None:
    """What the generator of the job's data said they were (their ``demos.json``), or None.

    :param job: a planned job
    """
    from sb3_cfp.datasets.provenance import demos_metadata

    return demos_metadata(job["data_files"])


def same_data(first: list[dict[str, Any]], second: list[dict[str, Any]]) -> bool:
    """Whether two data records (:func:`data_records`) name files of the same content (size and SHA-256, not path).

    :param first: one record
    :param second: the other
    """
    content = lambda records: [(r["bytes"], r["sha256"]) for r in records]  # noqa: E731
    return content(first) == content(second)


def check_same_data(earlier: list[dict[str, Any]] | None, now: list[dict[str, Any]], where: str) -> None:
    """Refuse to continue a job on other data than it started with (an earlier attempt, or its pretrained model).

    Files are compared by content (size and SHA-256), not by path.

    :param earlier: the data records of the earlier part (None: recorded before provenance existed; not compared)
    :param now: the data records of this attempt
    :param where: what the earlier part was, for the message
    :raises RuntimeError: naming both sets of files
    """
    if earlier is not None and not same_data(earlier, now):
        raise RuntimeError(
            f"the data files differ from those {where} was trained on: then {earlier}, now {now}. Put the earlier "
            "files back, or delete this job's folder to start it again on the new data"
        )


# ---------------------------------------------------------------------------------------------------- building
def make_env(config: Any) -> Any:
    """The training env of a run: ``gymnasium.make(env_id, **env_kwargs)``.

    :param config: a :class:`~sb3_cfp.experiments.grid.RunConfig`
    """
    import gymnasium as gym

    import sb3_cfp  # noqa: F401  (registers the env ids)

    return gym.make(config.env_id, **config.env_kwargs)


def build_model(config: Any, env: Any) -> Any:
    """A new model of the run's algorithm, seeded with the run's seed.

    :param config: a :class:`~sb3_cfp.experiments.grid.RunConfig`
    :param env: its training env
    """
    from sb3_cfp import registry

    return registry.algorithm_class(config.algo)("MlpPolicy", env, seed=config.seed, verbose=0, **config.kwargs)


def load_kwargs(config: Any) -> dict[str, Any]:
    """What a run sets on a loaded model: its post-offline settings (checked as the constructor checks them; the
    warm-up's by the model's ``set_warmup``, which ``load`` calls) and its seed.

    :param config: a :class:`~sb3_cfp.experiments.grid.RunConfig`
    """
    from sb3_cfp.common.checks import check_count

    kwargs = config.online_kwargs
    for name, low in (("learning_starts", 0), ("buffer_size", 1), ("stats_window_size", 1)):
        if name in kwargs:
            kwargs[name] = check_count(name, kwargs[name], low)
    return {**kwargs, "seed": config.seed}


def _attach_csv_logger(model: Any, folder: Path, attempt: int) -> None:
    from stable_baselines3.common.logger import CSVOutputFormat, Logger

    name = "progress.csv" if attempt == 1 else f"progress.attempt{attempt}.csv"
    model.set_logger(Logger(str(folder), [CSVOutputFormat(str(folder / name))]))


def _save_model(model: Any, path: Path) -> None:
    model.save(path)  # atomic (a temporary file renamed into place)


def run_phase(
    model: Any,
    phase: str,
    checkpoint_dir: Path,
    every: int,
    records: dict[str, Any],
    curve: OfflineCurve | None = None,
) -> None:
    """Run what remains of ``phase`` ('offline' or 'warmup') through the model's phase driver
    (:meth:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm.run_phases`), with a
    :class:`~sb3_cfp.common.callbacks.Checkpoint` every ``every`` updates and at the end of the phase (the run's
    records in each); keep the wall time (evaluations and saving excluded) and update count in
    ``records["compute"][phase]``. With ``curve`` (offline phase only) the policy is also evaluated every
    ``curve.every`` updates and at the end of the phase (:class:`OfflineCurve`), before the checkpoint of the same
    update; the curve travels in the checkpoints' records, so a resumed phase keeps its earlier points.

    :param model: the model (in ``phase``, or past it: then nothing runs)
    :param phase: 'offline' or 'warmup'
    :param checkpoint_dir: where the checkpoints go
    :param every: updates between checkpoints
    :param records: the job's records (stored in each checkpoint)
    :param curve: the offline learning curve to extend (None: no evaluation inside the phase)
    """
    from sb3_cfp.common.callbacks import Checkpoint, EveryNUpdates
    from sb3_cfp.common.phases import Phase

    if phase not in ("offline", "warmup"):
        raise ValueError(f"phase must be 'offline' or 'warmup', not {phase!r}")
    if curve is not None and phase != "offline":
        raise ValueError("an offline learning curve is evaluated in the offline phase only")
    compute = records["compute"].setdefault(phase, {"wall_s": 0.0, "updates": 0})
    if model.phase == phase:
        model.ensure_offline_data()  # loading the dataset is not compute of the phase
    evaluation_wall = lambda: records["compute"].get("evaluation", {}).get("wall_s", 0.0)  # noqa: E731
    start, wall_before, evaluation_before = time.perf_counter(), compute["wall_s"], evaluation_wall()

    def account() -> dict[str, Any]:
        spent = time.perf_counter() - start - checkpoint.wall_s - (evaluation_wall() - evaluation_before)
        compute["wall_s"] = wall_before + spent
        compute["updates"] = int(model.phase_state.updates(Phase(phase)))
        return records

    checkpoint = Checkpoint(checkpoint_dir, every, online_every=0, keep_last=1, extra=account)
    callbacks: list[Any] = [checkpoint]
    if curve is not None:
        callbacks.insert(0, EveryNUpdates(curve.every, lambda m: curve.evaluate(m, records), phases=("offline",)))
    model.run_phases("warmup" if phase == "offline" else "online", callback=callbacks)
    account()


class OfflineCurve:
    """The offline learning curve: the paper's evaluation protocol every ``every`` offline updates and at the end of
    the offline phase, appended to ``records["offline_curve"]`` (and written to ``path`` after each point).

    Each evaluation runs inside :func:`~sb3_cfp.common.checkpoints.isolated_rng`, so the offline phase trains
    exactly as it does without the curve (tested). Points are keyed by the update count; a point already in the
    records (a resumed phase) is not evaluated again.

    :param evaluator: an :class:`~sb3_cfp.experiments.evaluation.Evaluator`
    :param every: offline updates between points
    :param path: a JSON file that holds the curve (None: the records only)
    """

    def __init__(self, evaluator: Any, every: int, path: Path | None = None) -> None:
        self.evaluator = evaluator
        self.every = int(every)
        self.path = path

    def evaluate(self, model: Any, records: dict[str, Any]) -> None:
        """Evaluate ``model`` now (unless this update count already has a point) and record the point.

        :param model: the model in (or at the end of) its offline phase
        :param records: the job's records
        """
        from sb3_cfp.common.atomic import write_json

        points = records.setdefault("offline_curve", [])
        updates = int(model.offline_updates)
        if any(p["offline_updates"] == updates for p in points):
            return
        result = self.evaluator.evaluate(model)
        points.append(evaluation_entry(model, "offline", result))
        _count_evaluation(records, result)
        if self.path is not None:
            write_json(
                self.path,
                {"format": OFFLINE_CURVE_FORMAT, "every": self.every, "episodes": self.evaluator.episodes,
                 "episode_seed": self.evaluator.seed, "points": points},
            )  # fmt: skip


def evaluation_entry(model: Any, phase: str, result: dict[str, Any]) -> dict[str, Any]:
    """One evaluation as the records hold it: where in training it ran and the evaluator's result.

    :param model: the evaluated model
    :param phase: the phase that has just run ('offline', 'warmup' or 'online')
    :param result: :meth:`~sb3_cfp.experiments.evaluation.Evaluator.evaluate`'s result
    """
    return {
        "phase": phase,
        "online_steps": int(model.num_timesteps),
        "offline_updates": int(model.offline_updates),
        "warmup_updates": int(model.warmup_updates),
        **{k: v for k, v in result.items() if k != "wall_s"},
        "eval_wall_s": result["wall_s"],
    }


def _count_evaluation(records: dict[str, Any], result: dict[str, Any]) -> None:
    compute = records["compute"].setdefault("evaluation", {"wall_s": 0.0, "count": 0})
    compute["wall_s"] += result["wall_s"]
    compute["count"] += 1


def episode_seed(config: Any) -> int:
    """Seed of evaluation episode 0 of a run (episode ``i``: ``+ i``): ``evaluation.seed + 1000 * seed``.

    :param config: a :class:`~sb3_cfp.experiments.grid.RunConfig`
    """
    return int(config.evaluation["seed"]) + 1000 * int(config.seed)


def offline_evaluation_path(pretrained_dir: Path, config: Any) -> Path:
    """Where the evaluation after the offline phase of a shared pretrained model is kept (see the module docstring).

    :param pretrained_dir: ``pretrained/<key>``
    :param config: a run of that key (its protocol: episodes and episode seed)
    """
    return Path(pretrained_dir) / f"offline_evaluation_e{config.evaluation['episodes']}_s{episode_seed(config)}.json"


def share_offline_evaluation(pretrained_dir: Path, config: Any, entry: dict[str, Any]) -> None:
    """Write the evaluation after the offline phase of ``pretrained_dir/model.zip`` for every run of its key.

    :param pretrained_dir: ``pretrained/<key>``
    :param config: the run that evaluated it
    :param entry: its :func:`evaluation_entry`
    """
    from sb3_cfp.common.atomic import write_json

    path = offline_evaluation_path(pretrained_dir, config)
    from sb3_cfp.datasets.provenance import file_sha256

    model_hash = file_sha256(Path(pretrained_dir) / "model.zip")
    write_json(path, {"model_sha256": model_hash, "run_id": config.run_id, "evaluation": entry})


def offline_curve_for(config: Any, folder: Path) -> OfflineCurve | None:
    """The run's :class:`OfflineCurve` (None unless its grid sets ``evaluation.offline_every``), written to
    ``folder / "offline_curve.json"``.

    :param config: a :class:`~sb3_cfp.experiments.grid.RunConfig`
    :param folder: the job's folder
    """
    from sb3_cfp.experiments.evaluation import Evaluator

    every = config.evaluation.get("offline_every")
    if every is None:
        return None
    evaluator = Evaluator(config.env_id, config.env_kwargs, config.evaluation["episodes"], episode_seed(config))
    return OfflineCurve(evaluator, every, folder / "offline_curve.json")


# ---------------------------------------------------------------------------------------------------- pretrain
def run_pretrain(job: dict[str, Any]) -> dict[str, Any]:
    """The shared offline phase of a pretraining key (see the module docstring).

    :param job: ``{"job_id", "kind": "pretrain", "dir", "config", "shared_by"}``
    """
    from sb3_cfp.common.atomic import write_json
    from sb3_cfp.experiments.checkpoints import discard_checkpoints, latest_checkpoint, load_checkpoint, read_meta
    from sb3_cfp.experiments.grid import RunConfig
    from sb3_cfp.experiments.store import StatusFile, has_pretrained_model, shorter_pretraining

    config = RunConfig.from_dict(job["config"])
    folder = Path(job["dir"])
    key_hash = config.pretrain_key
    if has_pretrained_model(folder, key_hash):
        return {"skipped": True}
    folder.mkdir(parents=True, exist_ok=True)
    status = StatusFile(
        folder / "pretrain.json",
        key_hash,
        {"pretrain_key": key_hash, "pretrain_config": config.pretrain_config(), "shared_by": job["shared_by"]},
    )
    earlier_data = status.data.get("data")
    status.start()
    _note_threads(status)
    try:
        data = data_records(job)
        checkpoint_dir = folder / "checkpoints"
        checkpoint = latest_checkpoint(checkpoint_dir)
        if checkpoint is not None:  # the offline phase continues: on the data it started with
            check_same_data(earlier_data, data, "the earlier attempt of this offline phase")
        status.update(data=data)  # written now: the plateau report reads a running phase's curve with its data
        env = make_env(config)
        records: dict[str, Any] = {"compute": {}}
        shorter = None if checkpoint is not None else shorter_pretraining(folder.parent, config)
        curve = offline_curve_for(config, folder)
        if checkpoint is not None:
            records = read_meta(checkpoint)["extra"]
            model = load_checkpoint(checkpoint, config.algo, env, seed=config.seed)
            status.note(resumed_from=checkpoint.name)
        elif shorter is not None:
            model, records = _continue_shorter(shorter, config, env, data, curve)
            status.data["continued_from"] = records["continued_from"]
            status.note(continued_from=shorter.name)
        else:
            model = build_model(config, env)
        _attach_csv_logger(model, folder, status.attempt)
        run_phase(model, "offline", checkpoint_dir, config.checkpoint_every, records, curve)
        if curve is not None:
            curve.evaluator.close()
        _save_model(model, folder / "model.zip")  # with the random state at the end of the offline phase
        if curve is not None:  # its last point is the evaluation after the offline phase: shared with the runs
            share_offline_evaluation(folder, config, records["offline_curve"][-1])
        write_json(folder / "compute.json", records["compute"])
        status.data["compute"] = records["compute"]
        status.finish()
        discard_checkpoints(folder)
        env.close()
        return {"skipped": False}
    except BaseException as exc:
        status.fail(exc)
        raise


def _continue_shorter(
    shorter: Path, config: Any, env: Any, data: list[dict[str, Any]], curve: OfflineCurve | None
) -> tuple[Any, dict[str, Any]]:
    """The model and records of a finished shorter offline phase (:func:`~sb3_cfp.experiments.store.
    shorter_pretraining`), extended to ``config``'s offline budget: its compute is counted in this phase's, and its
    offline curve becomes the start of this one when both use the same protocol."""
    from sb3_cfp.experiments.checkpoints import load_model
    from sb3_cfp.experiments.store import IMPORTED_FILE, read_json

    info = read_json(shorter / "pretrain.json")
    check_same_data(info.get("data"), data, f"the shorter offline phase it continues ({shorter.name})")
    model = load_model(shorter / "model.zip", config.algo, env, seed=config.seed)
    done = int(model.offline_updates)
    model.extend_offline(int(config.kwargs["offline_steps"]))
    compute = read_json(shorter / "compute.json")
    earlier_phase = {
        "pretrain_key": shorter.name,
        "offline_updates": done,
        "offline_wall_s": compute.get("offline", {}).get("wall_s", 0.0),
    }
    if (shorter / IMPORTED_FILE).is_file():  # copied in with --pretrained-from
        earlier_phase["from_grid"] = read_json(shorter / IMPORTED_FILE)["from_grid"]
    compute.setdefault("offline", {})["continued_from"] = earlier_phase
    records: dict[str, Any] = {"compute": compute, "continued_from": earlier_phase}
    earlier = shorter / "offline_curve.json"
    if curve is not None and earlier.is_file():
        their = read_json(earlier)
        protocol = (their.get("every"), their.get("episodes"), their.get("episode_seed"))
        if protocol == (curve.every, curve.evaluator.episodes, curve.evaluator.seed):
            records["offline_curve"] = list(their["points"])
    return model, records


# ---------------------------------------------------------------------------------------------------- one run
class _OnlineHooks:
    """The SB3 callback of the online phase. At the start of each rollout (after the previous step's transition is
    stored and its updates are done) at a multiple of ``evaluation.every`` env steps it evaluates, at a multiple of
    ``checkpoint_every`` it saves a checkpoint (built lazily: this module imports no SB3 at import time)."""

    @staticmethod
    def make(run: _Run) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class OnlineHooks(BaseCallback):
            def __init__(self) -> None:
                super().__init__()
                self.last_step = int(run.model.num_timesteps)

            def _on_rollout_start(self) -> None:
                steps = int(self.model.num_timesteps)
                if steps <= self.last_step:
                    return
                self.last_step = steps
                if steps % run.config.evaluation["every"] == 0:
                    run.evaluate("online")
                if steps % run.config.checkpoint_every == 0 and steps < run.config.n_timesteps:
                    run.checkpoint()

            def _on_step(self) -> bool:
                return True

        return OnlineHooks()


class _Run:
    """One run in this process (see :func:`run_one`)."""

    def __init__(self, job: dict[str, Any]) -> None:
        from sb3_cfp.experiments.grid import RunConfig

        self.job = job
        self.config = RunConfig.from_dict(job["config"])
        self.folder = Path(job["dir"])
        self.checkpoint_dir = self.folder / "checkpoints"
        self.model: Any = None
        self.evaluator: Any = None
        self._eval_wall = 0.0
        self._online_mark = time.perf_counter()
        self.records = self._new_records()

    def _new_records(self) -> dict[str, Any]:
        config = self.config
        pretrained = self.job.get("pretrained_dir")
        return {
            "format": EVALUATIONS_FORMAT,
            "status": "running",
            "run_id": config.run_id,
            "algo": config.algo,
            "paradigm": config.paradigm,
            "env_id": config.env_id,
            "seed": config.seed,
            "setting": config.setting,
            "setting_label": config.setting_label,
            "config_hash": config.config_hash,
            "pretrain_key": config.pretrain_key,
            "pretrained": None
            if pretrained is None
            else {"key": config.pretrain_key, "dir": f"pretrained/{config.pretrain_key}", "shared_by": None},
            "protocol": {
                "episodes": config.evaluation["episodes"],
                "every": config.evaluation["every"],
                "episode_seed": self.eval_seed,
                "policy": "stochastic (noise sampled), open-loop chunks",
                "noise": "per episode: a generator seeded with the episode's seed",
                "success": "info['success'] (else info['is_success']) of each episode's last step",
            },
            "n_timesteps": config.n_timesteps,
            "evaluations": [],
            "compute": {},
            "resumed_from": [],
        }

    @property
    def eval_seed(self) -> int:
        """Seed of evaluation episode 0 of this run (episode i: + i)."""
        return episode_seed(self.config)

    # -------------------------------------------------------------------------------------------- records
    def evaluate(self, phase: str) -> None:
        """Evaluate now, append the entry to the records and write ``evaluations.json``.

        :param phase: the phase that has just run ('offline', 'warmup' or 'online')
        """
        result = self.evaluator.evaluate(self.model)
        _count_evaluation(self.records, result)
        self._eval_wall += result["wall_s"]
        self.records["evaluations"].append(evaluation_entry(self.model, phase, result))
        self._write_records()

    def reuse_evaluation(self, source: str, phase: str) -> None:
        """Record the evaluation of ``source`` again as that of ``phase``, marked ``reused_from``: used after a
        zero-update warm-up of a policy that acts without its critic (all but QC), which leaves the behaviour, and
        with the same seeds its evaluation, unchanged.

        :param source: the phase whose last evaluation is copied
        :param phase: the phase it stands for
        """
        previous = [e for e in self.records["evaluations"] if e["phase"] == source][-1]
        self.records["evaluations"].append({**previous, "phase": phase, "eval_wall_s": 0.0, "reused_from": source})
        self._write_records()

    def _shared_offline_evaluation(self) -> Path | None:
        """Where the evaluation after the offline phase of the shared pretrained model is kept (None without reuse)."""
        pretrained = self.job.get("pretrained_dir")
        return None if pretrained is None else offline_evaluation_path(Path(pretrained), self.config)

    def evaluate_offline(self) -> None:
        """The evaluation after the offline phase: reused from the shared pretrained model when another run with
        the same protocol already ran it on the same ``model.zip`` (see the module docstring), or from the last point
        of this run's own offline curve, else run (and shared)."""
        from sb3_cfp.datasets.provenance import file_sha256
        from sb3_cfp.experiments.store import read_json

        path = self._shared_offline_evaluation()
        curve = self.records.get("offline_curve") or [{}]
        if path is None and curve[-1].get("offline_updates") == self.model.offline_updates:
            # this run's own offline phase ended with a point of its curve: the same policy, the same protocol
            self.records["evaluations"].append({**curve[-1], "eval_wall_s": 0.0, "reused_from": "offline_curve"})
            self._write_records()
            return
        if path is None or int(self.model.num_timesteps) != 0:
            self.evaluate("offline")
            return
        model_hash = file_sha256(path.parent / "model.zip")
        if path.is_file():
            shared = read_json(path)
            if shared.get("model_sha256") == model_hash:
                entry = {**shared["evaluation"], "eval_wall_s": 0.0, "reused_from": f"pretrained/{path.parent.name}"}
                self.records["evaluations"].append(entry)
                self._write_records()
                return
        self.evaluate("offline")
        share_offline_evaluation(path.parent, self.config, self.records["evaluations"][-1])

    def has_evaluation(self, phase: str) -> bool:
        """Whether the records hold an evaluation of ``phase``.

        :param phase: 'offline', 'warmup' or 'online'
        """
        return any(e["phase"] == phase for e in self.records["evaluations"])

    def checkpoint(self) -> None:
        """Save an online checkpoint with the records so far."""
        from sb3_cfp.common.checkpoint_folder import save_checkpoint

        self._account_online()
        save_checkpoint(self.model, self.checkpoint_dir, extra=self.records)

    def _write_records(self) -> None:
        from sb3_cfp.common.atomic import write_json

        write_json(self.folder / "evaluations.json", self.records)

    def _account_online(self) -> None:
        """Move the online time since the last call into ``compute.online`` (without evaluation time)."""
        now = time.perf_counter()
        online = self.records["compute"].setdefault("online", {"wall_s": 0.0, "updates": 0, "env_steps": 0})
        online["wall_s"] += max(0.0, now - self._online_mark - self._eval_wall)
        self._online_mark, self._eval_wall = now, 0.0
        model = self.model
        online["updates"] = int(model._n_updates - model.offline_updates - model.warmup_updates)
        online["env_steps"] = int(model.num_timesteps)

    # -------------------------------------------------------------------------------------------- phases
    def _start_model(self, env: Any, status: Any) -> None:
        """Resume from the newest checkpoint, else load the shared pretrained model, else pretrain here."""
        from sb3_cfp.experiments.checkpoints import latest_checkpoint, load_checkpoint, load_model, read_meta
        from sb3_cfp.experiments.store import IMPORTED_FILE, read_json

        config = self.config
        data = data_records(self.job)
        checkpoint = latest_checkpoint(self.checkpoint_dir)
        pretrained = self.job.get("pretrained_dir")
        if checkpoint is not None:
            self.records = read_meta(checkpoint)["extra"]
            check_same_data(self.records.get("data"), data, "the earlier attempt of this run")
            # evaluations written after the checkpoint are redone by the resumed run
            self.records["resumed_from"].append(checkpoint.name)
            self.model = load_checkpoint(checkpoint, config.algo, env, **load_kwargs(config))
            status.note(resumed_from=checkpoint.name)
            _attach_csv_logger(self.model, self.folder, status.attempt)
        elif pretrained is not None:
            folder = Path(pretrained)
            # sb3_cfp.load puts back the random state saved at the end of the offline phase
            self.model = load_model(folder / "model.zip", config.algo, env, **load_kwargs(config))
            info = read_json(folder / "pretrain.json")
            check_same_data(info.get("data"), data, f"its pretrained model ({folder.name})")
            self.records["pretrained"]["shared_by"] = info.get("shared_by")
            self.records["compute"]["offline"] = {
                **info["compute"]["offline"],
                "shared_by": info.get("shared_by"),
                "computed_in": f"pretrained/{config.pretrain_key}",
            }
            if (folder / IMPORTED_FILE).is_file():  # copied in with --pretrained-from
                self.records["compute"]["offline"]["from_grid"] = read_json(folder / IMPORTED_FILE)["from_grid"]
            _attach_csv_logger(self.model, self.folder, status.attempt)
        else:
            self.model = build_model(config, env)
            _attach_csv_logger(self.model, self.folder, status.attempt)
        self.records["data"] = data
        demos = demos_record(self.job)
        if demos is not None:
            self.records["demos"] = demos
        if self.model.phase == "offline":  # no reuse: the offline phase runs (or continues) here
            # marked before the phase runs, so that its checkpoints (the one at its end too) carry the mark
            offline = self.records["compute"].setdefault("offline", {"wall_s": 0.0, "updates": 0})
            offline.update(shared_by=1, computed_in="this run")
            curve = offline_curve_for(config, self.folder)
            run_phase(self.model, "offline", self.checkpoint_dir, config.checkpoint_every, self.records, curve)
            if curve is not None:
                curve.evaluator.close()

    def _warmup(self) -> None:
        """The CFP warm-up, with a checkpoint every ``checkpoint_every`` updates and at its end."""
        run_phase(self.model, "warmup", self.checkpoint_dir, self.config.checkpoint_every, self.records)

    def run(self, status: Any) -> None:
        """Everything after the offline phase (and the offline phase itself without reuse).

        :param status: the run's status file
        """
        from sb3_cfp.experiments.evaluation import Evaluator

        config = self.config
        env = make_env(config)
        self._start_model(env, status)
        model = self.model
        self.evaluator = Evaluator(config.env_id, config.env_kwargs, config.evaluation["episodes"], self.eval_seed)
        self._eval_wall = 0.0
        done_steps = int(model.num_timesteps)
        self.records["evaluations"] = [e for e in self.records["evaluations"] if e["online_steps"] <= done_steps]
        if not self.has_evaluation("offline"):
            self.evaluate_offline()
        if model.paradigm == "cfp":
            self._warmup()
            if not self.has_evaluation("warmup"):
                if model.warmup_updates == 0 and not model.policy.acts_with_critic:
                    self.reuse_evaluation("offline", "warmup")
                else:
                    self.evaluate("warmup")
        remaining = config.n_timesteps - done_steps
        self._online_mark, self._eval_wall = time.perf_counter(), 0.0
        if remaining > 0:
            model.learn(
                remaining,
                callback=_OnlineHooks.make(self),
                reset_num_timesteps=done_steps == 0,
                log_interval=10,
            )
        self._account_online()
        if self.records["evaluations"][-1]["online_steps"] != config.n_timesteps:
            self.evaluate("online")
        _save_model(model, self.folder / "model.zip")
        self.records["status"] = "done"
        self._write_records()
        self.evaluator.close()
        env.close()


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One run of the grid (see the module docstring).

    :param job: ``{"job_id", "kind": "run", "dir", "config", "pretrained_dir"}``
    """
    from sb3_cfp.common.atomic import write_json
    from sb3_cfp.experiments.checkpoints import discard_checkpoints
    from sb3_cfp.experiments.store import StatusFile, is_done, read_json

    run = _Run(job)
    config = run.config
    if is_done(run.folder, config.config_hash):
        return {"skipped": True}
    run.folder.mkdir(parents=True, exist_ok=True)
    config_path = run.folder / "config.json"
    if config_path.is_file():
        if read_json(config_path).get("config_hash") != config.config_hash:
            raise RuntimeError(f"{config_path} belongs to another config; not touching it")
    else:
        write_json(
            config_path,
            {
                "config_hash": config.config_hash,
                "pretrain_key": config.pretrain_key,
                "reuses_pretrained": job.get("pretrained_dir") is not None,
                "config": config.to_dict(),
            },
        )
    status = StatusFile(run.folder / "status.json", config.config_hash, {"run_id": config.run_id})
    earlier = run.folder / "evaluations.json"
    if earlier.is_file():  # an unfinished attempt's record is kept; this attempt continues from its checkpoint
        os.replace(earlier, run.folder / f"evaluations.attempt{status.attempt}.json")
    status.start()
    _note_threads(status)
    try:
        run.run(status)
        status.finish()
        discard_checkpoints(run.folder)
        return {"skipped": False}
    except BaseException as exc:
        status.fail(exc)
        raise
