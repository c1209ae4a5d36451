import json

import numpy as np
import pytest

from skelevo.cli import main
from skelevo.replay import replay


def _run(tmp_path, name, *extra):
    out = tmp_path / name
    status = main(["run", "--out", str(out), "--threads", "2", *extra])
    return status, json.loads((out / "result.json").read_text()), out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """Two iterations of the default experiment, seed 3."""
    return _run(tmp_path_factory.mktemp("runs"), "short", "--seed", "3", "--max-iterations", "2")


def test_a_run_writes_the_result_with_its_history_and_config(short_run):
    status, result, out = short_run
    assert status in (0, 1) and result["success"] == (status == 0)
    for key in ("success", "iterations", "evaluations", "seed", "population_size", "history", "best", "config"):
        assert key in result
    assert result["seed"] == 3 and result["population_size"] == 10
    row = result["history"][0]
    assert row["iteration"] == 1 and 1 <= row["best"] <= 10
    assert sorted([row["best"], *row["cloned"], *row["elite"]]) == list(range(1, 11))
    assert len(row["fitness"]) == len(row["standing"]) == 10
    for skeleton in row["skeletons"]:
        assert {"peak_com_height_m", "peak_foot_lift_m", "total_impulse_body_weight_s"} <= set(skeleton)
    assert (out / "config.toml").exists() and (out / "seated_state.npy").exists()


def test_evaluations_count_the_initial_population_and_every_clone(short_run):
    _, result, _ = short_run
    clones = sum(len(row["cloned"]) for row in result["history"])
    assert result["evaluations"] == 10 + clones


def test_elites_keep_their_forces_and_fitness_into_the_next_iteration(short_run):
    _, result, _ = short_run
    if result["iterations"] < 2:
        pytest.skip("the run ended at the first iteration")
    first, second = result["history"][0], result["history"][1]
    for index in [first["best"], *first["elite"]]:
        before, after = first["skeletons"][index - 1], second["skeletons"][index - 1]
        assert before["forces_Ns"] == after["forces_Ns"] and before["fitness"] == after["fitness"]


def test_the_same_seed_and_config_give_the_same_result(short_run, tmp_path):
    _, result, _ = short_run
    _, again, _ = _run(tmp_path, "again", "--seed", "3", "--max-iterations", "2")
    for record in (result, again):
        record.pop("timings")
    assert again == result


def test_the_run_directory_replays_the_best_motion_exactly(short_run):
    _, result, out = short_run
    motion = replay(out)
    assert motion.fitness == result["best"]["fitness"]
    assert np.array_equal(motion.forces, result["best"]["forces_Ns"])
    assert 0 < motion.rise_start < len(motion.qpos)
