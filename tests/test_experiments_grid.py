"""Grid files: expansion, per-task defaults from zoo_configs, budget scaling, pretraining keys, presets, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from helpers import read_zoo_yaml, zoo_policy_kwargs

from sb3_cfp.experiments.grid import GridError, accepted_kwargs, load_grid, parse_policy_kwargs
from sb3_cfp.experiments.store import ResultsDirError, claim
from sb3_cfp.zoo.tables import PAPER_TASKS, WARMUP_STEPS_ROWS

REPO = Path(__file__).resolve().parents[1]
PRESETS = REPO / "experiments"
TASK = "cube-double-play-singletask-task2-v0"


def grid(**overrides):
    spec = {"name": "t", "algorithms": ["fql", "fql_cfp"], "envs": [TASK], "seeds": 2}
    spec.update(overrides)
    return spec


def test_expansion_counts_labels_and_zoo_defaults() -> None:
    g = load_grid(grid(algorithm_overrides={"fql_cfp": {"warmup_steps": [0, 10_000], "warmup_q_loss": [True, False]}}))
    assert len(g.runs) == 2 + 4 * 2  # fql: 1 setting x 2 seeds; fql_cfp: 4 settings x 2 seeds
    labels = sorted({r.setting_label for r in g.runs if r.algo == "fql_cfp"})
    assert labels == [
        "warmup_q_loss=false,warmup_steps=0",
        "warmup_q_loss=false,warmup_steps=10000",
        "warmup_q_loss=true,warmup_steps=0",
        "warmup_q_loss=true,warmup_steps=10000",
    ]
    fql = next(r for r in g.runs if r.algo == "fql")
    entry = read_zoo_yaml("fql")[TASK]
    assert fql.setting_label == "default" and fql.run_id == f"fql/{TASK}/default/seed0"
    assert fql.kwargs["alpha"] == entry["alpha"] == 300 and fql.kwargs["offline_steps"] == 1_000_000
    assert fql.kwargs["policy_kwargs"] == zoo_policy_kwargs(entry["policy_kwargs"])
    assert fql.n_timesteps == entry["n_timesteps"] and "n_timesteps" not in fql.kwargs
    assert fql.evaluation == {"episodes": 50, "every": 100_000, "seed": 100_000}


def test_unknown_env_id_uses_the_default_entry() -> None:
    g = load_grid(grid(envs=["cube-double-play-singletask-v0"], algorithms=["qc_cfp"], seeds=1))
    default = read_zoo_yaml("qc_cfp")["default"]
    run = g.runs[0]
    assert run.kwargs["offline_steps"] == default["offline_steps"] and run.kwargs["num_samples"] == 4
    assert run.env_kwargs == default["env_kwargs"]


def test_budget_scales_steps_and_networks() -> None:
    g = load_grid(grid(algorithms=["qcfql_nstep_cfp"], seeds=1, budget={"steps": 0.001, "width": 0.25, "depth": 2}))
    run = g.runs[0]
    assert run.kwargs["offline_steps"] == 1000 and run.n_timesteps == 1000
    assert run.kwargs["warmup_steps"] == round(WARMUP_STEPS_ROWS[TASK][2] * 0.001) == 10
    assert run.kwargs["learning_starts"] == 5 and run.kwargs["phase_log_interval"] == 5
    assert run.kwargs["policy_kwargs"]["net_arch"] == [128, 128]
    assert run.evaluation["every"] == 100 and run.checkpoint_every == 100
    assert run.kwargs["buffer_size"] == 1000  # never larger than the online steps: same behaviour, less memory
    # explicit overrides are absolute values, applied after the budget
    g = load_grid(grid(algorithms=["fql_cfp"], seeds=1, budget={"steps": 0.001}, overrides={"warmup_steps": 7}))
    assert g.runs[0].kwargs["warmup_steps"] == 7


def test_pretrain_key_is_shared_only_by_post_offline_settings() -> None:
    spec = grid(algorithms=["fql_cfp"], seeds=[0, 1])
    spec["overrides"] = {"warmup_steps": [0, 1000, 5000], "warmup_q_loss": [True, False], "learning_starts": [0, 10]}
    g = load_grid(spec)
    groups = g.pretrain_groups()
    assert len(g.runs) == 24 and len(groups) == 2  # one offline phase per seed
    assert all({r.seed for r in runs} == {runs[0].seed} for runs in groups.values())
    for changed in ({"alpha": [10, 20]}, {"batch_size": [16, 32]}, {"horizon": [1, 2]}, {"tau": [0.005, 0.01]}):
        g = load_grid(grid(algorithms=["fql_cfp"], seeds=1, overrides=changed))
        assert len(g.pretrain_groups()) == 2, changed
    both = load_grid(grid(seeds=1))
    assert len(both.pretrain_groups()) == 2  # O2O and CFP never share


def test_accepted_kwargs_follow_the_constructors() -> None:
    assert {"alpha", "normalize_q_loss", "offline_steps", "warmup_q_loss", "dataset_kwargs"} <= accepted_kwargs("fql")
    assert "num_samples" in accepted_kwargs("qc_cfp") and "num_samples" not in accepted_kwargs("fql")
    assert "bc_loss" in accepted_kwargs("qcfql_nstep") and "alpha" in accepted_kwargs("qcfql")
    assert "seed" not in accepted_kwargs("fql")


def test_policy_kwargs_are_parsed_without_evaluating_code() -> None:
    assert parse_policy_kwargs("dict(net_arch=[512, 512], n_critics=2)") == {"net_arch": [512, 512], "n_critics": 2}
    assert parse_policy_kwargs({"net_arch": [8]}) == {"net_arch": [8]}
    for bad in ("__import__('os').system('true')", "dict(net_arch=list(range(3)))", "dict(**x)"):
        with pytest.raises(GridError, match="cannot parse policy_kwargs"):
            parse_policy_kwargs(bad)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"algorithms": ["fql", "sac"]}, r"unknown algorithm 'sac'; expected one of \['fql'"),
        ({"envs": ["cube-double-play-singletask-task9-v0"]}, "unknown env id 'cube-double-play-singletask-task9-v0'"),
        ({"overrides": {"alphaa": 3}}, r"\['alphaa'\] is not an argument of FQL \(algorithm 'fql'\)"),
        ({"algorithms": ["qc"], "overrides": {"alpha": 3}}, r"\['alpha'\] is not an argument of QC"),
        ({"overrides": {"warmup_steps": [0, 10]}}, r"only apply to CFP variants; 'fql' is conventional O2O"),
        ({"algorithms": []}, "the grid has no algorithms"),
        ({"envs": []}, "the grid has no envs"),
        ({"seeds": 0}, "seeds must be at least 1"),
        ({"seeds": [1, 1]}, "seeds lists a seed twice"),
        ({"overrides": {"alpha": []}}, "override 'alpha' is an empty list"),
        ({"budget": {"steps": -1}}, "budget.steps must be a positive number"),
        ({"budget": {"stepz": 1}}, "unknown budget keys"),
        ({"evaluation": {"episodes": 0}}, "evaluation.episodes must be an integer >= 1"),
        ({"algorithm_overrides": {"qc": {"num_samples": 4}}}, "names 'qc', which is not among the grid's algorithms"),
        ({"tasks": [TASK]}, r"unknown grid keys \['tasks'\]"),
        # the paper entry's learning_starts 5000 is not scaled by an n_timesteps override: no online update
        ({"overrides": {"n_timesteps": 200}}, "200 online steps with learning_starts 5000 make no online update"),
        ({"budget": {"steps": 1e-6}, "overrides": {"learning_starts": 5}}, "1 online steps with learning_starts 5"),
    ],
)
def test_bad_grids_name_the_problem(change: dict, message: str) -> None:
    with pytest.raises(GridError, match=message):
        load_grid(grid(**change))


def test_empty_or_missing_grid_file(tmp_path: Path) -> None:
    (tmp_path / "empty.yml").write_text("")
    with pytest.raises(GridError, match="the grid is empty"):
        load_grid(tmp_path / "empty.yml")
    with pytest.raises(GridError, match="does not exist"):
        load_grid(tmp_path / "nope.yml")
    (tmp_path / "list.yml").write_text("- fql\n")
    with pytest.raises(GridError, match="a grid must be a YAML mapping"):
        load_grid(tmp_path / "list.yml")


def _snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {str(p): (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*")) if p.is_file()}


def test_results_directory_belongs_to_one_grid(tmp_path: Path) -> None:
    first = load_grid(grid(seeds=1))
    claim(tmp_path / "res", first)
    assert json.loads((tmp_path / "res" / "grid.json").read_text())["grid_hash"] == first.grid_hash
    assert yaml.safe_load((tmp_path / "res" / "grid.yml").read_text()) == grid(seeds=1)
    claim(tmp_path / "res", load_grid(grid(seeds=1)))  # the same grid again: accepted
    before = _snapshot(tmp_path / "res")
    with pytest.raises(ResultsDirError, match=r"holds the results of another grid .* 2 runs not in it"):
        claim(tmp_path / "res", load_grid(grid(seeds=2)))
    with pytest.raises(ResultsDirError, match="runs with a different config"):
        claim(tmp_path / "res", load_grid(grid(seeds=1, overrides={"batch_size": 8})))
    assert _snapshot(tmp_path / "res") == before  # nothing changed
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ResultsDirError, match="is not empty and holds no grid.json"):
        claim(tmp_path / "other", first)
    assert sorted(p.name for p in (tmp_path / "other").iterdir()) == ["notes.txt"]


# ------------------------------------------------------------------------------------------------- presets
def test_preset_paper_main() -> None:
    g = load_grid(PRESETS / "paper_main.yml")
    assert len(g.runs) == 8 * 28 * 5
    assert [r.env_id for r in g.runs if r.algo == "fql" and r.seed == 0] == list(PAPER_TASKS)
    cube = next(r for r in g.runs if r.algo == "qcfql_nstep_cfp" and r.env_id == PAPER_TASKS[9])
    assert cube.kwargs["warmup_steps"] == 100_000 and cube.kwargs["offline_steps"] == 1_000_000
    assert cube.n_timesteps == 1_000_000 and cube.evaluation == {"episodes": 50, "every": 100_000, "seed": 100_000}


def test_preset_warmup_ablations() -> None:
    steps = load_grid(PRESETS / "paper_warmup_steps.yml")
    assert {r.algo for r in steps.runs} == {"qcfql_nstep_cfp", "qcfql_cfp"}
    values = sorted({r.setting["warmup_steps"] for r in steps.runs})
    assert values[0] == 0 and values[-1] == 100_000
    assert len(steps.pretrain_groups()) == len(steps.runs) // len(values)  # one offline phase per setting group
    qloss = load_grid(PRESETS / "paper_warmup_qloss.yml")
    assert {r.algo for r in qloss.runs} == {"fql_cfp", "qcfql_cfp", "qcfql_nstep_cfp"}
    assert {r.setting["warmup_q_loss"] for r in qloss.runs} == {True, False}
    assert len(qloss.pretrain_groups()) == len(qloss.runs) // 2


def test_preset_cpu_small_is_small() -> None:
    g = load_grid(PRESETS / "cpu_small.yml")
    assert len(g.runs) == 8
    assert all(r.kwargs["offline_steps"] <= 5000 and r.n_timesteps <= 5000 for r in g.runs)


def test_show_lists_runs_and_shared_offline_phases(tmp_path: Path, capsys) -> None:
    from sb3_cfp.experiments.__main__ import main

    spec = grid(algorithms=["fql_cfp"], overrides={"warmup_steps": [0, 10]})
    (tmp_path / "g.yml").write_text(yaml.safe_dump(spec))
    assert main(["show", str(tmp_path / "g.yml")]) == 0
    out = capsys.readouterr().out
    assert "4 runs: 2 (algorithm, setting) pairs of 1 algorithms x 1 envs x 2 seeds" in out
    assert "2 distinct offline phases" in out and out.count(": 2 runs") == 2
    (tmp_path / "bad.yml").write_text(yaml.safe_dump(grid(algorithms=["nope"])))
    assert main(["show", str(tmp_path / "bad.yml")]) == 2
    assert "unknown algorithm 'nope'" in capsys.readouterr().err


def test_show_into_a_closed_pipe_ends_quietly() -> None:
    import subprocess
    import sys

    # The paper grid's listing (about 110 kB) is larger than a pipe's buffer, so the writer meets the closed pipe.
    show = f"{sys.executable} -m sb3_cfp.experiments show {PRESETS / 'paper_main.yml'}"
    cmd = f"{show} | head -n 1; exit ${{PIPESTATUS[0]}}"
    proc = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.stdout.startswith("paper_main: 1120 runs")
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr
    assert proc.returncode == 141


def test_free_cores_is_within_the_affinity_mask() -> None:
    import os

    from sb3_cfp.experiments.runner import free_cores

    assert 1 <= free_cores() <= len(os.sched_getaffinity(0))


def test_preset_cpu_lift_scripted_shares_offline_phases() -> None:
    g = load_grid(PRESETS / "cpu_lift_scripted.yml")
    assert len(g.runs) == 6 and len(g.pretrain_groups()) == 4
    assert all(r.kwargs["dataset"].endswith("lift_scripted.hdf5") for r in g.runs)


def test_runs_are_ordered_seed_by_seed() -> None:
    """A grid stopped part-way has every method at the same number of seeds."""
    g = load_grid(grid(seeds=[3, 1, 2], algorithm_overrides={"fql_cfp": {"warmup_steps": [0, 10_000]}}))
    seeds = [r.seed for r in g.runs]
    assert seeds == [3] * 3 + [1] * 3 + [2] * 3
    assert [r.algo for r in g.runs[:3]] == ["fql", "fql_cfp", "fql_cfp"]


def test_preset_cpu_study_lift() -> None:
    g = load_grid(PRESETS / "cpu_study_lift.yml")
    assert {(r.algo, r.seed) for r in g.runs} == {(a, s) for a in ("fql", "fql_cfp") for s in range(5)}
    for run in g.runs:
        assert run.kwargs["offline_steps"] == 10_000 and run.n_timesteps == 20_000
        assert run.kwargs["policy_kwargs"]["net_arch"] == [128, 128] and run.kwargs["alpha"] == 1000
        assert run.kwargs.get("warmup_steps", 0) == (2000 if run.algo == "fql_cfp" else 0)
        assert run.evaluation["episodes"] == 50 and run.evaluation["every"] == 10_000


@pytest.mark.parametrize(
    "study_name",
    [
        "cpu_study_lift",
        "plateau_study_cube",
        "plateau_study_cube_150k",
        "plateau_study_cube_25demos",
        "plateau_study_cube_25demos_qcfql",
        "plateau_study_cube_triple_25demos",
    ],
)
def test_preset_control_spends_the_study_updates_offline(study_name: str) -> None:
    study = {r.run_id: r for r in load_grid(PRESETS / f"{study_name}.yml").runs}
    control = load_grid(PRESETS / f"{study_name}_control.yml")
    assert {r.run_id for r in control.runs} == set(study)
    for run in control.runs:
        twin = study[run.run_id]
        updates = twin.kwargs["offline_steps"] + twin.kwargs.get("warmup_steps", 0) + twin.n_timesteps
        assert run.kwargs["offline_steps"] == updates and run.kwargs.get("warmup_steps", 0) == 0
        same = {k: v for k, v in run.kwargs.items() if k not in ("offline_steps", "warmup_steps", "buffer_size")}
        assert same == {k: v for k, v in twin.kwargs.items() if k in same}


@pytest.mark.parametrize(
    ("probe_name", "study_name"),
    [
        ("plateau_probe_cube", "plateau_study_cube"),
        ("plateau_probe_cube_150k", "plateau_study_cube_150k"),
        ("plateau_probe_cube_25demos", "plateau_study_cube_25demos"),
        ("plateau_probe_cube_25demos", "plateau_warmup_steps_cube_25demos"),
        ("plateau_probe_cube_25demos", "plateau_warmup_qloss_cube_25demos"),
        ("plateau_study_cube_25demos_qcfql", "plateau_warmup_qloss_cube_25demos_qcfql"),
    ],
)
def test_plateau_study_starts_from_its_probe_models(probe_name: str, study_name: str) -> None:
    """Each study run of a method and seed the probe has starts from the probe's pretrained model: the pretraining
    keys agree, or (an ablation naming an online-only setting the probe left at its default) the phases are the same
    (:func:`~sb3_cfp.experiments.store.same_offline_phase`), so ``--pretrained-from`` the probe's results imports
    them instead of training again. A method or seed the probe lacks trains its own."""
    from sb3_cfp.experiments.store import same_offline_phase

    probe = {(r.algo, r.seed): r for r in load_grid(PRESETS / f"{probe_name}.yml").runs}
    shared = [
        (probe[r.algo, r.seed], r) for r in load_grid(PRESETS / f"{study_name}.yml").runs if (r.algo, r.seed) in probe
    ]
    assert shared
    for theirs, mine in shared:
        assert theirs.pretrain_key == mine.pretrain_key or same_offline_phase(
            theirs.pretrain_config(), mine.pretrain_config()
        ), mine.run_id


# ------------------------------------------------------------------------------------------- validation, hashes
def test_committed_grids_keep_their_hashes() -> None:
    """Results on disk are keyed by config hashes: every committed grid expands to the runs, hashes and pretraining
    keys it had (``tests/grid_hashes.json``; a new grid adds its line there)."""
    import hashlib

    from sb3_cfp.experiments.grid import canonical_json

    expected = json.loads((Path(__file__).parent / "grid_hashes.json").read_text())
    assert sorted(expected) == sorted(p.name for p in PRESETS.glob("*.yml"))
    for name, want in expected.items():
        g = load_grid(PRESETS / name)
        keys = sorted({r.pretrain_key for r in g.runs})
        got = {"runs": len(g.runs), "grid_hash": g.grid_hash,
               "pretrain_keys_sha256": hashlib.sha256(canonical_json(keys).encode()).hexdigest()}  # fmt: skip
        assert got == want, name


def test_committed_results_still_match_their_grids() -> None:
    """Each committed results manifest (docs/results/*/records/*/grid.json) names the config hash and pretraining key
    that its grid file gives every run today."""
    manifests = sorted((REPO / "docs" / "results").glob("*/records/*/grid.json"))
    assert len(manifests) >= 10
    for manifest_path in manifests:
        manifest = json.loads(manifest_path.read_text())
        g = load_grid(PRESETS / f"{manifest['name']}.yml")
        assert g.grid_hash == manifest["grid_hash"], manifest_path
        runs = {r.run_id: (r.config_hash, r.pretrain_key) for r in g.runs}
        assert runs == {r["run_id"]: (r["config_hash"], r["pretrain_key"]) for r in manifest["runs"]}


def _grid_text(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "g.yml"
    path.write_text(text)
    return path


GRID_TEXT = f"name: t\nalgorithms: [fql]\nenvs: [{TASK}]\nseeds: 2\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (GRID_TEXT + "seeds: 3\n", r"line 5: key 'seeds' is given twice \(first on line 4\)"),
        (
            GRID_TEXT + "overrides:\n  alpha: 3\n  batch_size: 8\n  alpha: 10\n",
            r"line 8: key 'alpha' is given twice \(first on line 6\)",
        ),
        (
            GRID_TEXT + "overrides:\n  policy_kwargs: {net_arch: [8], net_arch: [16]}\n",
            r"line 6: key 'net_arch' is given twice \(first on line 6\)",
        ),
    ],
)
def test_a_key_given_twice_is_refused(tmp_path: Path, text: str, message: str) -> None:
    path = _grid_text(tmp_path, text)
    with pytest.raises(GridError, match=rf"grid file '{path}': {message}"):
        load_grid(path)


def test_yaml_merge_keys_are_not_duplicates(tmp_path: Path) -> None:
    text = GRID_TEXT + "base: &base {alpha: 3, batch_size: 8}\n"
    path = _grid_text(
        tmp_path, text.replace("base: &base", "description: &base") + "overrides: {<<: *base, alpha: 5}\n"
    )
    assert load_grid(path).runs[0].kwargs["alpha"] == 5


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"seeds": [0, -1]}, r"seeds\[1\]: expected an integer 0 <= seed < 2\*\*32 \(SB3's seed range\), got -1"),
        ({"seeds": [2**32]}, r"seeds\[0\]: expected an integer 0 <= seed < 2\*\*32 .* got 4294967296"),
        ({"seeds": [1, "2", True]}, r"2 problems:\n  - seeds\[1\]: .* got '2'\n  - seeds\[2\]: .* got True"),
        ({"seeds": 2**32 + 1}, r"seeds must be at least 1 \(and at most 2\*\*32"),
        ({"seeds": "five"}, r"seeds: expected a positive integer \(a count\) or a non-empty list .* \(str\)"),
        ({"algorithms": 5}, r"algorithms: expected a list of names \(or one name\), got 5 \(int\)"),
        ({"algorithms": ["fql", 3]}, r"algorithms\[1\]: expected a name \(string\), got 3"),
        ({"envs": {"a": 1}}, r"envs: expected a list of names .* \(dict\)"),
        ({"overrides": [1]}, r"overrides: expected a mapping of settings, got \[1\] \(list\)"),
        ({"overrides": {"buffer_size": "big"}}, "fql/.*: buffer_size must be an integer, got 'big'"),
    ],
)
def test_bad_values_name_the_key_and_what_was_expected(change: dict, message: str) -> None:
    with pytest.raises(GridError, match=message):
        load_grid(grid(**change))


def test_every_problem_is_reported_at_once(tmp_path: Path) -> None:
    spec = grid(algorithms=["fql", "sac"], seeds=[0, -3], evaluation={"episodes": 0, "every": 0}, tasks=[TASK])
    spec["overrides"] = {"alphaa": 3}
    path = _grid_text(tmp_path, yaml.safe_dump(spec))
    with pytest.raises(GridError) as info:
        load_grid(path)
    message = str(info.value)
    assert message.startswith(f"grid file '{path}' has 6 problems:")
    assert len(info.value.problems) == 6
    for part in ("unknown grid keys ['tasks']", "unknown algorithm 'sac'", "seeds[1]:", "evaluation.episodes",
                 "evaluation.every", "['alphaa'] is not an argument of FQL"):  # fmt: skip
        assert part in message


def test_a_binary_file_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "model.zip"
    path.write_bytes(b"PK\x03\x04\x14\x00\x00\x00\x08\x00\xa0\xff")
    with pytest.raises(GridError, match=rf"grid file '{path}' is not UTF-8 text \(byte 10 is b'\\xa0'\)"):
        load_grid(path)
    path.write_bytes(b"name: t\x00\x01\n")
    with pytest.raises(GridError, match=rf"grid file '{path}' is not valid YAML"):
        load_grid(path)
