"""The OfflineDataset record, its npz round trip and the loader dispatch."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import make_dataset

from sb3_cfp.datasets import DatasetError, OfflineDataset, load_dataset, load_npz


def test_npz_round_trip(tmp_path) -> None:
    data = make_dataset(3)
    data.save_npz(tmp_path / "d.npz")
    loaded = load_dataset(str(tmp_path / "d.npz"))
    for key, value in data.to_dict().items():
        np.testing.assert_array_equal(getattr(loaded, key), value)
    assert loaded.num_episodes == data.num_episodes == 3
    # a benchmark loader's arguments (a saved model's dataset_kwargs) with a file: named, not a TypeError
    with pytest.raises(DatasetError, match=r"takes no arguments but the name; got \['dataset_dir'\]"):
        load_dataset(str(tmp_path / "d.npz"), dataset_dir="data/ogbench_demos/x")


def test_raw_ogbench_npz_gets_a_pointer_to_the_env_id(tmp_path) -> None:
    data = make_dataset(1)
    np.savez(
        tmp_path / "cube-double-play-v0.npz",
        observations=data.observations,
        actions=data.actions,
        terminals=data.terminals,
    )
    with pytest.raises(DatasetError, match="load it by its env id"):
        load_dataset(str(tmp_path / "cube-double-play-v0.npz"))
    with pytest.raises(DatasetError, match="does not exist"):
        load_npz(tmp_path / "missing.npz")


def test_last_row_is_an_episode_end_and_subset() -> None:
    data = make_dataset(2).to_dict()
    data["terminals"] = np.zeros_like(data["terminals"])
    ds = OfflineDataset.from_dict(data, name="open-ended")
    assert ds.terminals[-1] == 1.0 and ds.num_episodes == 1
    sub = ds.subset(5)
    assert len(sub) == 5 and sub.terminals[-1] == 1.0
    with pytest.raises(DatasetError, match="cannot take"):
        ds.subset(0)


def test_unknown_name_and_bad_type() -> None:
    with pytest.raises(DatasetError, match="no dataset loader recognises"):
        load_dataset("pendulum-expert")
    with pytest.raises(DatasetError, match="non-empty string"):
        load_dataset("")
