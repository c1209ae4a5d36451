import json
import tomllib

import mujoco
import numpy as np
import pytest

from skelevo.cli import main
from skelevo.config import load_config
from skelevo.model import build_model
from skelevo.motion import replay
from skelevo.skeleton import load_skeleton


def _run(tmp_path, name, *extra):
    out = tmp_path / name
    status = main(
        ["run", "--task", "crouch", "--out", str(out), "--threads", "2", "--no-render", "--no-export", *extra]
    )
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


def test_the_run_directory_records_whether_the_bones_collide(short_run, tmp_path):
    _, result, out = short_run
    assert tomllib.loads((out / "config.toml").read_text())["physics"]["self_collision"] is False
    solid = tmp_path / "solid.toml"
    solid.write_text("[physics]\nself_collision = true\n")
    _, _, again = _run(tmp_path, "solid", "--config", str(solid), "--seed", "3", "--max-iterations", "1")
    assert tomllib.loads((again / "config.toml").read_text())["physics"]["self_collision"] is True
    assert load_config(again / "config.toml", whole=True).physics.self_collision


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


def test_one_thread_gives_the_same_result_as_two(short_run, tmp_path):
    _, result, out = short_run
    argv = ["--task", "crouch", "--threads", "1", "--seed", "3", "--max-iterations", "2", "--no-render", "--no-export"]
    status = main(["run", "--out", str(tmp_path / "one"), *argv])
    single = json.loads((tmp_path / "one" / "result.json").read_text())
    assert status in (0, 1)
    assert single["history"] == result["history"] and single["best"] == result["best"]


def test_the_run_directory_replays_the_best_motion_exactly(short_run):
    _, result, out = short_run
    motion = replay(out)
    assert motion.fitness == result["best"]["fitness"]
    assert np.array_equal(motion.forces, result["best"]["forces_Ns"])
    assert 0 < motion.rise_start < len(motion.qpos)


def test_a_run_keeps_its_own_config_when_the_task_it_names_changes(short_run, tmp_path):
    """The run directory's config.toml is the whole config: a shipped task that changed
    since (here: the file now names another task) does not change what it replays."""
    import shutil

    _, result, out = short_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    text = (copy / "config.toml").read_text()
    (copy / "config.toml").write_text(text.replace('task = "crouch"', 'task = "supine"'))
    assert 'task = "supine"' in (copy / "config.toml").read_text()
    motion = replay(copy)
    assert motion.fitness == result["best"]["fitness"]


def test_the_default_experiment_stands_every_skeleton_up_plausibly(tmp_path):
    status, result, _ = _run(tmp_path, "default")
    assert status == 0 and result["success"] and result["iterations"] <= 40
    last = result["history"][-1]
    assert all(last["standing"]) and result["standing_at_end"] == 10
    for skeleton in last["skeletons"]:
        assert skeleton["peak_foot_lift_m"] <= 0.10  # no hop
        assert skeleton["peak_com_height_m"] <= 1.0 + 0.06  # no throw: CoM ends near 1.0 m


def test_a_standing_final_pose_is_a_human_standing(tmp_path):
    status, result, out = _run(tmp_path, "stand", "--seed", "1")
    assert status == 0
    motion = replay(out)
    assert motion.standing
    config = load_config(out / "config.toml")
    built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
    data = mujoco.MjData(built.model)
    data.qpos[:] = motion.qpos[-1]
    mujoco.mj_forward(built.model, data)
    knees = [np.degrees(motion.qpos[-1][built.hinge_qpos[k][0]]) for k in ("L-Knee", "R-Knee")]
    assert max(knees) < 20  # nearly straight
    assert data.site("Head:centroid").xpos[2] > 1.55
    soles = data.sensordata[built.sensors.soles].reshape(-1, 3)
    assert np.all(np.abs(soles[:, 2]) < 0.02)  # both feet flat on the floor
    head, hips = data.site("Head:centroid").xpos, data.sensordata[built.sensors.hips].reshape(-1, 3).mean(axis=0)
    assert head[2] > hips[2] > soles[:, 2].max() + 0.8
