"""Bad input gets a clear error naming the problem."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import PointEnv, make_dataset, make_model

from sb3_cfp import FQL, FQL_CFP, QC, QCFQLNStep
from sb3_cfp.datasets import DatasetError, OfflineDataset


def _arrays(n: int = 10) -> dict[str, np.ndarray]:
    d = make_dataset(6).to_dict()
    assert len(d["rewards"]) >= n
    return {k: v[:n].copy() for k, v in d.items()}


def test_dataset_missing_key() -> None:
    data = _arrays()
    del data["masks"]
    with pytest.raises(DatasetError, match="missing required key.*masks"):
        OfflineDataset.from_dict(data, name="broken")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("actions", np.zeros((9, 2), np.float32), "'actions' has shape"),
        ("rewards", np.zeros((10, 2), np.float32), "'rewards' has shape"),
        ("observations", np.zeros(10, np.float32), "'observations' must have shape"),
        ("rewards", np.array(["a"] * 10), "dtype"),
        ("next_observations", np.full((10, 4), np.nan, np.float32), "NaN or inf"),
        ("actions", np.full((10, 2), np.inf, np.float32), "NaN or inf"),
        ("masks", np.full(10, 0.5, np.float32), "only 0/1"),
    ],
)
def test_dataset_bad_fields(field: str, value: np.ndarray, message: str) -> None:
    data = _arrays()
    data[field] = value
    with pytest.raises(DatasetError, match=message):
        OfflineDataset.from_dict(data, name="broken")


def test_dataset_dims_must_match_env() -> None:
    data = _arrays()
    data["observations"] = np.zeros((10, 5), np.float32)
    data["next_observations"] = np.zeros((10, 5), np.float32)
    model = FQL("MlpPolicy", PointEnv(), dataset=OfflineDataset.from_dict(data, name="five-dim"), offline_steps=2)
    with pytest.raises(DatasetError, match="observation dim 5 does not match"):
        model.learn(2)
    data = _arrays()
    data["actions"] = np.full((10, 2), 3.0, np.float32)
    model = FQL("MlpPolicy", PointEnv(), dataset=OfflineDataset.from_dict(data, name="loud"), offline_steps=2)
    with pytest.raises(DatasetError, match="outside the env action bounds"):
        model.pretrain()


def test_unknown_env_id() -> None:
    with pytest.raises(ValueError, match="unknown env id 'cube-dubble-play-singletask-task2-v0'"):
        FQL_CFP("MlpPolicy", "cube-dubble-play-singletask-task2-v0")


def test_unknown_dataset_name() -> None:
    model = FQL("MlpPolicy", PointEnv(), dataset="no-such-dataset", offline_steps=2)
    with pytest.raises(DatasetError, match="no dataset loader recognises 'no-such-dataset'"):
        model.learn(2)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(offline_steps=-1), "offline_steps must be >= 0"),
        (dict(warmup_steps=-5), "warmup_steps must be >= 0"),
        (dict(batch_size=0), "batch_size must be >= 1"),
        (dict(offline_steps=2.5), "offline_steps must be an integer"),
        (dict(gamma=1.5), "gamma must lie in"),
        (dict(tau=0.0), "tau must lie in"),
        (dict(alpha=-1.0), "alpha must lie in"),
        (dict(alpha=float("nan")), "alpha must lie in"),
        (dict(learning_rate=-3e-4), "learning_rate must lie in"),
        (dict(q_agg="max"), "q_agg must be 'mean' or 'min'"),
        (dict(horizon=0), "horizon must be >= 1"),
        (dict(flow_steps=0), "flow_steps must be >= 1"),
        (dict(offline_ratio=1.5), "offline_ratio must lie in"),
    ],
)
def test_invalid_hyperparameters(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        FQL_CFP("MlpPolicy", PointEnv(), dataset=make_dataset(1), **kwargs)


def test_invalid_algorithm_specific_settings() -> None:
    with pytest.raises(ValueError, match="has no warm-up phase"):
        FQL("MlpPolicy", PointEnv(), warmup_steps=100)
    with pytest.raises(ValueError, match="num_samples must be >= 1"):
        QC("MlpPolicy", PointEnv(), num_samples=0)
    with pytest.raises(ValueError, match="bc_loss must be one of"):
        QCFQLNStep("MlpPolicy", PointEnv(), bc_loss="l1")
    with pytest.raises(RuntimeError, match="conventional O2O"):
        FQL("MlpPolicy", PointEnv(), dataset=make_dataset(1)).pretrain_bc()


@pytest.mark.parametrize("steps", [0, -3])
def test_learn_needs_positive_timesteps(steps: int) -> None:
    model = make_model("fql_cfp")
    with pytest.raises(ValueError, match="total_timesteps must be >= 1"):
        model.learn(steps)
    assert model.phase == "offline" and model.offline_updates == 0  # nothing ran, nothing changed


def test_failed_load_leaves_trained_model_intact(tmp_path) -> None:
    model = make_model("fql_cfp", offline_steps=3)
    model.learn(2)
    model.save(tmp_path / "good.zip")
    size = (tmp_path / "good.zip").stat().st_size
    bad = make_model("fql_cfp", dataset=None)
    bad.set_dataset("not-a-dataset")
    with pytest.raises(DatasetError):
        bad.learn(2)
    assert (tmp_path / "good.zip").stat().st_size == size
    FQL_CFP.load(tmp_path / "good.zip", env=PointEnv())
