"""The grid file: algorithms x env ids x seeds x settings, and its expansion into fully resolved runs.

A grid is a YAML mapping (see ``docs/experiments.md`` for every key)::

    name: warmup_ablation
    algorithms: [qcfql_nstep_cfp, qcfql_cfp]
    envs: [cube-double-play-singletask-task2-v0]
    seeds: 5                      # or a list [0, 1, 2]
    budget: {steps: 0.01, width: 0.25, depth: 2}
    overrides:                    # constructor arguments, n_timesteps or env_kwargs
      warmup_steps: [0, 10000]    # a list is a sweep: settings are the product of all sweeps
    evaluation: {episodes: 50, every: 100000}

Each run starts from the RL Zoo entry of its algorithm and env id in ``zoo_configs/<algo>.yml`` (the ``default``
entry for an id without one, as RL Zoo does), scaled by the budget, then overridden. A run's identity is the hash
of everything that defines it (:attr:`RunConfig.config_hash`); runs that share their offline phase share a
:attr:`RunConfig.pretrain_key`.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import hashlib
import inspect
import itertools
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml

from sb3_cfp import registry
from sb3_cfp.zoo.budget import STEP_KEYS, BudgetError, check_online_updates, default_learning_starts, scale_count
from sb3_cfp.zoo.configs import default_config_dir, read_config

T = TypeVar("T")

GRID_KEYS: frozenset[str] = frozenset(
    {
        "name",
        "description",
        "algorithms",
        "envs",
        "seeds",
        "config_dir",
        "budget",
        "overrides",
        "algorithm_overrides",
        "evaluation",
        "checkpoint_every",
        "reuse_pretrained",
    }
)
"""The keys a grid file may hold."""

RUN_LEVEL_KEYS: frozenset[str] = frozenset({"n_timesteps", "env_kwargs"})
"""Override keys that are not constructor arguments: online env steps, and the env factory's keyword arguments."""

FIXED_KEYS: frozenset[str] = frozenset({"seed", "verbose", "tensorboard_log", "policy", "env", "_init_setup_model"})
"""Constructor arguments a grid does not override (seeds come from ``seeds``; logging is the runner's)."""

ZOO_RUN_KEYS: frozenset[str] = frozenset({"n_timesteps", "policy", "env_kwargs"})
"""RL Zoo entry keys that are not constructor arguments but that the runner understands."""

CFP_ONLY_KEYS: frozenset[str] = frozenset({"warmup_steps", "warmup_q_loss"})
"""Settings of the CFP warm-up, which conventional O2O variants do not have."""

ONLINE_ONLY_KEYS: frozenset[str] = frozenset(
    {
        "warmup_steps",
        "warmup_q_loss",
        "n_timesteps",
        "learning_starts",
        "train_freq",
        "gradient_steps",
        "buffer_size",
        "stats_window_size",
    }
)
"""Settings the offline phase never reads: two runs that differ only in these share one pretrained checkpoint.

Each is read after the offline phase only (the warm-up, or SB3's online loop and its replay buffer, which is
re-created at load time) and each is set by ``load(path, **kwargs)`` before ``_setup_model`` re-creates what
depends on it. Everything else (the algorithm, env id and env kwargs, dataset and its kwargs, seed, offline steps,
networks, batch size, learning rate, gamma, tau, horizon, flow steps, alpha / N, q_agg, offline_ratio, logging
interval, ...) is part of the pretraining key, including settings the offline phase of one paradigm does not read
(e.g. tau under CFP): the rule is conservative."""

DEFAULT_EVALUATION: dict[str, Any] = {"episodes": 50, "every": 100_000, "seed": 100_000}
"""The paper's protocol as the references run it: 50 episodes every 100k online steps (scaled by ``budget.steps``);
episode ``i`` of run seed ``s`` resets its env with seed ``evaluation.seed + 1000 * s + i`` at every evaluation."""

OPTIONAL_EVALUATION: tuple[str, ...] = ("offline_every",)
"""Evaluation keys without a default (absent: not part of the config hash). ``offline_every``: also evaluate every
this many offline updates during the offline phase (scaled by ``budget.steps``): the offline learning curve."""


SEED_RANGE: tuple[int, int] = (0, 2**32)
"""Seeds SB3 accepts (``numpy.random.seed``): ``0 <= seed < 2**32``."""


class GridError(ValueError):
    """A grid file that cannot be run, with a message naming every problem found.

    :param message: the message
    :param problems: the problems it lists, one line each (default: the message itself)
    """

    def __init__(self, message: str, problems: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.problems: tuple[str, ...] = tuple(problems) or (message,)


class Problems:
    """The problems of one grid, collected so that a grid reports all of them at once (:meth:`raise_if_any`)."""

    def __init__(self) -> None:
        self.found: list[str] = []

    def add(self, message: str) -> None:
        """Record a problem.

        :param message: what is wrong, starting with the key path (e.g. ``seeds[2]: ...``)
        """
        self.found.append(message)

    def check(self, function: Callable[..., T], *args: Any, default: T) -> T:
        """``function(*args)``, or ``default`` after recording the :class:`GridError` it raised.

        :param function: a check that raises :class:`GridError`
        :param args: its arguments
        :param default: the value to go on with when it fails
        """
        try:
            return function(*args)
        except GridError as exc:
            self.found.extend(exc.problems)
            return default

    def raise_if_any(self, origin: str) -> None:
        """Raise one :class:`GridError` listing every problem found so far.

        :param origin: the grid, as messages name it (``grid file 'g.yml'``)
        :raises GridError: when a problem was found
        """
        if not self.found:
            return
        unique = list(dict.fromkeys(self.found))
        if len(unique) == 1:
            raise GridError(f"{origin}: {unique[0]}", unique)
        lines = "".join(f"\n  - {problem}" for problem in unique)
        raise GridError(f"{origin} has {len(unique)} problems:{lines}", unique)


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much smaller than the configs a grid runs.

    :param steps: factor on offline, warm-up and online steps, ``learning_starts``, the logging interval, the
        evaluation interval and the checkpoint interval (positive values stay >= 1, 0 stays 0)
    :param width: factor on every hidden-layer width of ``policy_kwargs.net_arch``
    :param depth: number of hidden layers (None: the config's)
    """

    steps: float = 1.0
    width: float = 1.0
    depth: int | None = None

    @classmethod
    def of(cls, value: Any) -> Budget:
        """Parse the ``budget`` mapping of a grid.

        :param value: None or a mapping with ``steps``, ``width``, ``depth``
        """
        if value is None:
            return cls()
        if not isinstance(value, Mapping):
            raise GridError(f"budget must be a mapping with keys steps, width, depth; got {value!r}")
        unknown = set(value) - {"steps", "width", "depth"}
        if unknown:
            raise GridError(f"unknown budget keys {sorted(unknown)}; expected steps, width, depth")
        steps, width, depth = value.get("steps", 1.0), value.get("width", 1.0), value.get("depth")
        for name, factor in (("steps", steps), ("width", width)):
            if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not factor > 0:
                raise GridError(f"budget.{name} must be a positive number, got {factor!r}")
        if depth is not None and (isinstance(depth, bool) or not isinstance(depth, int) or depth < 1):
            raise GridError(f"budget.depth must be a positive integer, got {depth!r}")
        return cls(float(steps), float(width), depth)

    def scale_steps(self, value: int) -> int:
        """``value * steps``, rounded, at least 1 unless ``value`` is 0.

        :param value: a step count of the config
        """
        return scale_count(value, self.steps)

    def scale_net_arch(self, net_arch: Any) -> Any:
        """Scale widths and set the depth of a ``net_arch`` list (or of each list of a ``dict(pi=..., qf=...)``).

        :param net_arch: hidden-layer widths
        """
        if isinstance(net_arch, Mapping):
            return {key: self.scale_net_arch(value) for key, value in net_arch.items()}
        widths = [max(1, int(round(w * self.width))) for w in net_arch]
        if self.depth is not None and widths:
            widths = [widths[0]] * self.depth
        return widths


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One run of a grid, fully resolved: everything it needs, nothing from elsewhere.

    :param algo: RL Zoo key (one of :data:`sb3_cfp.registry.KEYS`)
    :param env_id: gymnasium id
    :param seed: the run's seed
    :param setting: the swept override values of this run (``{}`` when nothing is swept)
    :param kwargs: the constructor's keyword arguments (``policy_kwargs`` as a mapping)
    :param n_timesteps: online environment steps
    :param env_kwargs: keyword arguments of ``gymnasium.make`` for the training and the evaluation env
    :param evaluation: ``episodes``, ``every`` (online env steps) and ``seed``
    :param checkpoint_every: offline / warm-up updates and online env steps between checkpoints
    """

    algo: str
    env_id: str
    seed: int
    setting: dict[str, Any]
    kwargs: dict[str, Any]
    n_timesteps: int
    env_kwargs: dict[str, Any]
    evaluation: dict[str, Any]
    checkpoint_every: int

    @property
    def paradigm(self) -> str:
        """``o2o`` or ``cfp``."""
        return registry.entry(self.algo).paradigm

    @property
    def setting_label(self) -> str:
        """``default``, or the swept values as ``key=value`` joined by commas (sorted by key)."""
        return setting_label(self.setting)

    @property
    def run_id(self) -> str:
        """``<algo>/<env_id>/<setting label>/seed<seed>``: the run's folder under ``runs/``."""
        return f"{self.algo}/{self.env_id}/{self.setting_label}/seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy."""
        return json.loads(canonical_json(dataclasses.asdict(self)))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        """Inverse of :meth:`to_dict`.

        :param data: a mapping as written by :meth:`to_dict`
        """
        return cls(**{field.name: copy.deepcopy(data[field.name]) for field in dataclasses.fields(cls)})

    @property
    def config_hash(self) -> str:
        """SHA-256 of the whole resolved config: a finished run with the same hash is the same run."""
        return _sha256(self.to_dict())

    def pretrain_config(self) -> dict[str, Any]:
        """What the offline phase depends on: the config without the values of :data:`ONLINE_ONLY_KEYS` (their names
        stay: runs that share a checkpoint set the same attributes on it) and without evaluation settings."""
        kwargs = {k: v for k, v in self.kwargs.items() if k not in ONLINE_ONLY_KEYS}
        return json.loads(
            canonical_json(
                {"algo": self.algo, "env_id": self.env_id, "env_kwargs": self.env_kwargs, "seed": self.seed}
                | {"kwargs": kwargs, "online_keys": sorted(set(self.kwargs) & ONLINE_ONLY_KEYS)}
            )
        )

    @property
    def pretrain_key(self) -> str:
        """16 hex digits of the hash of :meth:`pretrain_config`: runs with equal keys share one offline phase."""
        return _sha256(self.pretrain_config())[:16]

    @property
    def online_kwargs(self) -> dict[str, Any]:
        """The constructor arguments a run sets on a loaded pretrained model (:data:`ONLINE_ONLY_KEYS`)."""
        return {k: copy.deepcopy(v) for k, v in self.kwargs.items() if k in ONLINE_ONLY_KEYS}


@dataclasses.dataclass(frozen=True)
class Grid:
    """A parsed, validated grid.

    :param name: the grid's name
    :param spec: the grid mapping as read (kept verbatim in the results directory)
    :param runs: the resolved runs, in grid order (algorithm, env, setting, seed)
    :param reuse_pretrained: share one offline phase between runs with equal pretraining keys
    """

    name: str
    spec: dict[str, Any]
    runs: tuple[RunConfig, ...]
    reuse_pretrained: bool = True

    @property
    def grid_hash(self) -> str:
        """SHA-256 over the sorted run hashes and the reuse switch: two grids with equal hashes run the same runs."""
        return _sha256({"runs": sorted(r.config_hash for r in self.runs), "reuse_pretrained": self.reuse_pretrained})

    def pretrain_groups(self) -> dict[str, list[RunConfig]]:
        """Pretraining key -> the runs that share it (insertion order)."""
        groups: dict[str, list[RunConfig]] = {}
        for run in self.runs:
            groups.setdefault(run.pretrain_key, []).append(run)
        return groups


# ----------------------------------------------------------------------------------------------------- helpers
def canonical_json(value: Any) -> str:
    """JSON with sorted keys and tuples as lists: the form that is hashed.

    :param value: JSON-compatible data
    """
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable: {value!r}")


def _sha256(value: Any) -> str:
    return hashlib.sha256(canonical_json(value).encode()).hexdigest()


def setting_label(setting: Mapping[str, Any]) -> str:
    """``default`` for no sweep, else ``key=value`` pairs sorted by key and joined by commas.

    :param setting: swept override values
    """
    if not setting:
        return "default"
    return ",".join(f"{key}={_label_value(setting[key])}" for key in sorted(setting))


def _label_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float, str)):
        return str(value)
    return canonical_json(value).replace("/", "_")


def parse_policy_kwargs(value: Any) -> dict[str, Any]:
    """A ``policy_kwargs`` as RL Zoo YAMLs write it (a string ``"dict(net_arch=[...], n_critics=2)"``), parsed
    without evaluating code: a ``dict(...)`` call whose keyword values are literals, or a mapping.

    :param value: the YAML value
    :raises GridError: for anything else
    """
    if value is None:
        return {}
    if isinstance(value, Mapping):
        return dict(value)
    if not isinstance(value, str):
        raise GridError(f"policy_kwargs must be a mapping or a 'dict(...)' string, got {value!r}")
    try:
        node = ast.parse(value.strip(), mode="eval").body
        if isinstance(node, ast.Dict):
            return dict(ast.literal_eval(node))
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict"):
            raise ValueError("not a dict(...) call")
        if node.args or any(kw.arg is None for kw in node.keywords):
            raise ValueError("only keyword arguments are supported")
        return {kw.arg: ast.literal_eval(kw.value) for kw in node.keywords if kw.arg is not None}
    except (SyntaxError, ValueError) as exc:
        raise GridError(f"cannot parse policy_kwargs {value!r} safely ({exc}); use dict(key=literal, ...)") from None


def accepted_kwargs(algo: str) -> frozenset[str]:
    """The keyword arguments the constructor of ``algo`` accepts: the parameters of its own ``__init__`` and of
    every base class ``__init__`` its ``**kwargs`` reach (up to the first one without ``**kwargs``).

    :param algo: an RL Zoo key
    """
    cls = registry.algorithm_class(algo)
    names: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        parameters = inspect.signature(init).parameters.values()
        names.update(
            p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"
        )
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return frozenset(names - FIXED_KEYS)


def _check_override_names(algo: str, overrides: Mapping[str, Any], where: str) -> None:
    allowed = accepted_kwargs(algo) | RUN_LEVEL_KEYS
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        cls = registry.entry(algo).class_name
        raise GridError(
            f"{where}: {unknown} {'is not an argument' if len(unknown) == 1 else 'are not arguments'} of {cls} "
            f"(algorithm {algo!r}); accepted: {sorted(allowed)}"
        )
    if registry.entry(algo).paradigm == "o2o":
        cfp_only = sorted(set(overrides) & CFP_ONLY_KEYS)
        if cfp_only:
            raise GridError(
                f"{where}: {cfp_only} only apply to CFP variants; {algo!r} is conventional O2O and has no warm-up. "
                "Put them under algorithm_overrides for the *_cfp algorithms, or drop the O2O algorithm"
            )


def _sweeps(overrides: Mapping[str, Any]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Constant overrides, and the list of swept combinations (``[{}]`` when nothing is swept)."""
    constant = {k: v for k, v in overrides.items() if not isinstance(v, list)}
    swept = {k: v for k, v in overrides.items() if isinstance(v, list)}
    for key, values in swept.items():
        if not values:
            raise GridError(f"override {key!r} is an empty list: a sweep needs at least one value")
        if len({canonical_json(v) for v in values}) != len(values):
            raise GridError(f"override {key!r} lists a value twice: {values}")
    keys = sorted(swept)
    combos = [dict(zip(keys, values)) for values in itertools.product(*(swept[k] for k in keys))]
    return constant, combos


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _type_name(value: Any) -> str:
    return "null" if value is None else type(value).__name__


def _seeds(value: Any) -> list[int]:
    """The seeds of ``seeds``: a count ``n`` (seeds ``0 .. n-1``) or a list, each in :data:`SEED_RANGE`."""
    low, high = SEED_RANGE
    if _is_int(value):
        if not 1 <= value <= high:
            raise GridError(f"seeds: {value} seeds; seeds must be at least 1 (and at most 2**32, SB3's seed range)")
        return list(range(value))
    if not isinstance(value, list) or not value:
        raise GridError(
            f"seeds: expected a positive integer (a count) or a non-empty list of integers, got {value!r} "
            f"({_type_name(value)})"
        )
    problems = [
        f"seeds[{i}]: expected an integer {low} <= seed < 2**32 (SB3's seed range), got {seed!r}"
        for i, seed in enumerate(value)
        if not (_is_int(seed) and low <= seed < high)
    ]
    if not problems and len(set(value)) != len(value):
        problems.append(f"seeds lists a seed twice: {value}")
    if problems:
        raise GridError("; ".join(problems), problems)
    return list(value)


def _names(spec: Mapping[str, Any], key: str) -> list[str]:
    value = spec.get(key)
    if isinstance(value, str):
        value = [value]
    if value is None or value == []:
        raise GridError(f"the grid has no {key}: give a non-empty list")
    if not isinstance(value, list):
        raise GridError(f"{key}: expected a list of names (or one name), got {value!r} ({_type_name(value)})")
    wrong = [f"{key}[{i}]: expected a name (string), got {v!r}" for i, v in enumerate(value) if not isinstance(v, str)]
    if wrong:
        raise GridError("; ".join(wrong), wrong)
    if len(set(value)) != len(value):
        raise GridError(f"{key} lists a name twice: {value}")
    return value


def _check_algorithm(algo: str) -> bool:
    if algo not in registry.KEYS:
        raise GridError(f"algorithms: unknown algorithm {algo!r}; expected one of {list(registry.KEYS)}")
    return True


def _check_env_id(env_id: str) -> bool:
    import gymnasium as gym

    if env_id not in gym.registry:
        close = [k for k in gym.registry if k.split("-")[0] == env_id.split("-")[0]][:6]
        hint = f"; similar registered ids: {close}" if close else ""
        raise GridError(f"envs: unknown env id {env_id!r} (not registered with gymnasium){hint}")
    return True


def zoo_entry(config: Mapping[str, Any], env_id: str, algo: str) -> dict[str, Any]:
    """The RL Zoo entry of ``env_id`` in a parsed ``<algo>.yml``, else its ``default`` entry (as RL Zoo does).

    :param config: the parsed YAML
    :param env_id: gymnasium id
    :param algo: the algorithm (for the error message)
    """
    if env_id in config:
        return copy.deepcopy(config[env_id])
    if "default" in config:
        return copy.deepcopy(config["default"])
    raise GridError(f"zoo config of {algo!r} has no entry for {env_id!r} and no 'default' entry")


def resolve_entry(entry: Mapping[str, Any], budget: Budget, algo: str, env_id: str) -> dict[str, Any]:
    """An RL Zoo entry scaled by the budget: ``n_timesteps``, ``env_kwargs`` and constructor arguments.

    :param entry: the entry
    :param budget: the grid's budget
    :param algo: the algorithm (for error messages)
    :param env_id: the env id (for error messages)
    """
    entry = dict(entry)
    policy = entry.pop("policy", "MlpPolicy")
    if policy != "MlpPolicy":
        raise GridError(f"zoo entry {algo}/{env_id}: policy {policy!r} is not supported (MlpPolicy only)")
    unsupported = sorted(set(entry) - accepted_kwargs(algo) - ZOO_RUN_KEYS)
    if unsupported:
        raise GridError(f"zoo entry {algo}/{env_id}: keys {unsupported} are not supported by the experiments runner")
    entry["policy_kwargs"] = parse_policy_kwargs(entry.get("policy_kwargs"))
    entry.setdefault("env_kwargs", {})
    for key in STEP_KEYS:
        if key in entry and entry[key] is not None:
            entry[key] = budget.scale_steps(int(entry[key]))
    if "net_arch" in entry["policy_kwargs"]:
        entry["policy_kwargs"]["net_arch"] = budget.scale_net_arch(entry["policy_kwargs"]["net_arch"])
    return entry


def _apply(entry: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Overrides replace entry values; ``policy_kwargs`` and ``env_kwargs`` mappings are merged key by key."""
    result = copy.deepcopy(entry)
    for key, value in overrides.items():
        if key == "policy_kwargs":
            result[key] = {**result.get(key, {}), **parse_policy_kwargs(value)}
        elif key in ("env_kwargs", "dataset_kwargs") and isinstance(value, Mapping):
            result[key] = {**(result.get(key) or {}), **copy.deepcopy(dict(value))}
        else:
            result[key] = copy.deepcopy(value)
    return result


def _evaluation(value: Any, budget: Budget) -> dict[str, Any]:
    value = {} if value is None else value
    if not isinstance(value, Mapping):
        raise GridError(f"evaluation must be a mapping with episodes, every, seed; got {value!r}")
    known = (*DEFAULT_EVALUATION, *OPTIONAL_EVALUATION)
    unknown = set(value) - set(known)
    if unknown:
        raise GridError(f"unknown evaluation keys {sorted(unknown)}; expected {sorted(known)}")
    result = {**DEFAULT_EVALUATION, **value}
    wrong = [
        f"evaluation.{key} must be an integer >= {low}, got {result[key]!r}"
        for key, low in (("episodes", 1), ("every", 1), ("seed", 0), ("offline_every", 1))
        if key in result and (not _is_int(result[key]) or result[key] < low)
    ]
    if wrong:
        raise GridError("; ".join(wrong), wrong)
    for key in ("every", "offline_every"):
        if key in result:
            result[key] = budget.scale_steps(result[key])
    return result


# ----------------------------------------------------------------------------------------------------- loading
class UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, but a mapping that holds a key twice (at any depth) is an error, not its last value.

    Every repeated key is recorded in :attr:`duplicates` (with both line numbers); :func:`read_grid_file` reports
    them all.
    """

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self.duplicates: list[str] = []

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # '<<' merges: keys given beside them override by design
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
                seen.setdefault(key, line)
            except TypeError:  # an unhashable key: the base class reports it
                continue
            if first is not None:
                self.duplicates.append(f"line {line}: key {key!r} is given twice (first on line {first})")
        return super().construct_mapping(node, deep)


def read_grid_file(path: str | Path) -> Any:
    """Parse a grid file with :class:`UniqueKeyLoader`.

    :param path: the YAML file
    :raises GridError: naming the file when it is missing, not UTF-8 text, not YAML, or repeats a key
    """
    path = Path(path)
    origin = f"grid file {str(path)!r}"
    if not path.is_file():
        raise GridError(f"{origin} does not exist")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise GridError(
            f"{origin} is not UTF-8 text (byte {exc.start} is {exc.object[exc.start : exc.start + 1]!r}): a grid is a "
            "YAML text file"
        ) from None
    try:
        loader = UniqueKeyLoader(text)
        try:
            spec = loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise GridError(f"{origin} is not valid YAML: {exc}") from None
    problems = Problems()
    for duplicate in loader.duplicates:
        problems.add(duplicate)
    problems.raise_if_any(origin)
    return spec


def load_grid(source: str | Path | Mapping[str, Any], base_dir: str | Path | None = None) -> Grid:
    """Read, validate and expand a grid.

    :param source: a YAML file, or the grid mapping itself
    :param base_dir: directory that relative ``config_dir`` paths refer to (default: the file's directory, or the
        working directory for a mapping)
    :raises GridError: naming the file and every problem found (each with its key path and what was expected)
    """
    if isinstance(source, Mapping):
        spec: Any = copy.deepcopy(dict(source))
        base = Path(base_dir) if base_dir is not None else Path.cwd()
        default_name, origin = "grid", "the grid"
    else:
        path = Path(source)
        spec = read_grid_file(path)
        base = Path(base_dir) if base_dir is not None else path.parent
        default_name, origin = path.stem, f"grid file {str(path)!r}"
    if spec is None:
        raise GridError(f"{origin}: the grid is empty")
    if not isinstance(spec, Mapping):
        raise GridError(f"{origin}: a grid must be a YAML mapping, got {_type_name(spec)}")
    return expand_grid(spec, base, default_name, origin)


def _checkpoint_every(value: Any, evaluation: Mapping[str, Any], budget: Budget) -> int:
    if value is None:
        return int(evaluation["every"])
    if not _is_int(value) or value < 1:
        raise GridError(f"checkpoint_every must be a positive integer, got {value!r}")
    return budget.scale_steps(value)


def _overrides(spec: Mapping[str, Any], algorithms: Sequence[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    overrides = spec.get("overrides") or {}
    per_algo = spec.get("algorithm_overrides") or {}
    problems = []
    if not isinstance(overrides, Mapping):
        problems.append(f"overrides: expected a mapping of settings, got {overrides!r} ({_type_name(overrides)})")
        overrides = {}
    if not isinstance(per_algo, Mapping) or not all(isinstance(v, Mapping) for v in per_algo.values()):
        problems.append("algorithm_overrides must map algorithm keys to mappings of overrides")
        per_algo = {}
    problems += [
        f"algorithm_overrides names {algo!r}, which is not among the grid's algorithms"
        for algo in per_algo
        if algo not in algorithms
    ]
    if problems:
        raise GridError("; ".join(problems), problems)
    return dict(overrides), dict(per_algo)


def _reuse(value: Any) -> bool:
    if not isinstance(value, bool):
        raise GridError(f"reuse_pretrained must be true or false, got {value!r}")
    return value


def _name(value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise GridError(f"name must be a non-empty string, got {value!r}")
    return value


def _config_path(config_dir: Path, algo: str) -> Path:
    path = config_dir / f"{algo}.yml"
    if not path.is_file():
        raise GridError(f"config_dir: no zoo config for {algo!r}: {str(path)!r} does not exist")
    return path


def _zoo_run_entry(config: Mapping[str, Any], env_id: str, algo: str, budget: Budget) -> dict[str, Any]:
    return resolve_entry(zoo_entry(config, env_id, algo), budget, algo, env_id)


def _run_entry(
    base_entry: Mapping[str, Any], overrides: Mapping[str, Any], where: str, algo: str, label: str
) -> tuple[dict, int, dict]:
    """The constructor arguments, online steps and env kwargs of one setting (refused if its online phase would make
    no update)."""
    entry = _apply(dict(base_entry), overrides)
    n_timesteps = entry.pop("n_timesteps", None)
    if not _is_int(n_timesteps) or n_timesteps < 1:
        raise GridError(f"{where}: n_timesteps must be a positive integer, got {n_timesteps!r}")
    env_kwargs = entry.pop("env_kwargs") or {}
    if not isinstance(env_kwargs, Mapping):
        raise GridError(f"{where}: env_kwargs must be a mapping, got {env_kwargs!r}")
    learning_starts = entry.get("learning_starts", default_learning_starts(registry.algorithm_class(algo)))
    try:
        check_online_updates(n_timesteps, int(learning_starts), f"{where} {label}")
    except BudgetError as exc:
        raise GridError(str(exc)) from None
    if "buffer_size" in entry and not _is_int(entry["buffer_size"]):
        raise GridError(f"{where}: buffer_size must be an integer, got {entry['buffer_size']!r}")
    if "buffer_size" in entry:
        # the ring never wraps when it holds every online step: same behaviour, less memory
        entry["buffer_size"] = min(int(entry["buffer_size"]), n_timesteps)
    return entry, n_timesteps, dict(env_kwargs)


def expand_grid(spec: Mapping[str, Any], base_dir: Path, default_name: str = "grid", origin: str = "the grid") -> Grid:
    """Validate a grid mapping and expand it into its runs (see :func:`load_grid`).

    Every check runs before anything is expanded further, and all problems are reported together.

    :param spec: the grid mapping
    :param base_dir: directory for a relative ``config_dir``
    :param default_name: name when the grid has none
    :param origin: how messages name the grid (e.g. ``grid file 'g.yml'``)
    :raises GridError: listing every problem found
    """
    import sb3_cfp  # noqa: F401  (registers the env ids)

    problems = Problems()
    unknown = set(spec) - GRID_KEYS
    if unknown:
        problems.add(f"unknown grid keys {sorted(unknown, key=str)}; expected some of {sorted(GRID_KEYS)}")
    algorithms = problems.check(_names, spec, "algorithms", default=[])
    algorithms = [algo for algo in algorithms if problems.check(_check_algorithm, algo, default=False)]
    envs = problems.check(_names, spec, "envs", default=[])
    envs = [env_id for env_id in envs if problems.check(_check_env_id, env_id, default=False)]
    if "seeds" not in spec:
        problems.add("the grid has no seeds: give a count or a list")
    seeds = problems.check(_seeds, spec.get("seeds"), default=[]) if "seeds" in spec else []
    budget = problems.check(Budget.of, spec.get("budget"), default=Budget())
    evaluation = problems.check(_evaluation, spec.get("evaluation"), budget, default=dict(DEFAULT_EVALUATION))
    checkpoint_every = problems.check(_checkpoint_every, spec.get("checkpoint_every"), evaluation, budget, default=1)
    overrides, per_algo = problems.check(_overrides, spec, algorithms, default=({}, {}))
    reuse = problems.check(_reuse, spec.get("reuse_pretrained", True), default=True)
    name = problems.check(_name, spec.get("name", default_name), default=default_name)
    config_dir = Path(spec["config_dir"]) if spec.get("config_dir") else default_config_dir()
    if not config_dir.is_absolute():
        config_dir = base_dir / config_dir
    runs: list[RunConfig] = []
    for algo in algorithms:
        merged = {**overrides, **per_algo.get(algo, {})}
        where = "overrides" if algo not in per_algo else f"overrides / algorithm_overrides.{algo}"
        problems.check(_check_override_names, algo, merged, where, default=None)
        constant, combos = problems.check(_sweeps, merged, default=({}, []))
        config_path = problems.check(_config_path, config_dir, algo, default=None)
        if config_path is None:
            continue
        config = read_config(config_path)
        for env_id in envs:
            base_entry = problems.check(_zoo_run_entry, config, env_id, algo, budget, default=None)
            if base_entry is None:
                continue
            for combo in combos:
                run_entry = problems.check(
                    _run_entry, base_entry, {**constant, **combo}, f"{algo}/{env_id}", algo, setting_label(combo),
                    default=None,
                )  # fmt: skip
                if run_entry is None:
                    continue
                entry, n_timesteps, env_kwargs = run_entry
                runs.extend(
                    RunConfig(
                        algo=algo,
                        env_id=env_id,
                        seed=seed,
                        setting=copy.deepcopy(combo),
                        kwargs=copy.deepcopy(entry),
                        n_timesteps=n_timesteps,
                        env_kwargs=dict(env_kwargs),
                        evaluation=dict(evaluation),
                        checkpoint_every=int(checkpoint_every),
                    )
                    for seed in seeds
                )
    problems.raise_if_any(origin)
    # seed-major order: a grid stopped part-way has every method at the same number of seeds
    runs.sort(key=lambda run: seeds.index(run.seed))
    ids = [run.run_id for run in runs]
    if len(set(ids)) != len(ids):
        raise GridError(f"{origin}: two runs of the grid have the same id (algorithm, env, setting label, seed)")
    return Grid(name=name, spec=copy.deepcopy(dict(spec)), runs=tuple(runs), reuse_pretrained=reuse)


def describe_runs(runs: Sequence[RunConfig]) -> str:
    """A one-line summary: counts of algorithms, envs, settings, seeds and runs.

    :param runs: runs of a grid
    """
    count = lambda attr: len({canonical_json(getattr(r, attr)) for r in runs})  # noqa: E731
    pairs = len({(r.algo, r.setting_label) for r in runs})
    return (
        f"{len(runs)} runs: {pairs} (algorithm, setting) pairs of {count('algo')} algorithms x "
        f"{count('env_id')} envs x {count('seed')} seeds"
    )
