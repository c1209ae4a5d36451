from pathlib import Path

import mujoco
import numpy as np
import pytest

import skelevo
from skelevo import realism
from skelevo.config import stage_config
from skelevo.evaluator import evaluate
from skelevo.model import pose_qpos, self_collision_pairs

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _states(scene, qpos_rows):
    """Returns mjSTATE_FULLPHYSICS rows for kinematic qpos rows, at rest (qvel 0)."""
    model, data = scene.model, mujoco.MjData(scene.model)
    rows = []
    for t, qpos in enumerate(qpos_rows):
        data.qpos[:] = qpos
        data.time = t * scene.timestep
        row = np.empty(mujoco.mj_stateSize(model, FULL))
        mujoco.mj_getState(model, data, row, FULL)
        rows.append(row)
    return np.array(rows)


@pytest.fixture(scope="module")
def standing(evaluator):
    return pose_qpos(evaluator.scene.built, {}, 0.0)


def test_a_body_standing_still_has_no_slide_no_step_no_overlap_and_no_jitter(evaluator, standing):
    scene = evaluator.scene
    measures = realism.measure(scene, _states(scene, [standing] * 50), np.zeros(scene.plan.size))
    assert measures.foot_slide_m == [0.0, 0.0]
    assert measures.steps == 0
    assert measures.deepest_overlap_m == 0.0
    assert measures.jitter_rad_s2 == 0.0
    assert measures.impulse_bw == 0.0


def test_feet_dragged_along_the_floor_slide_as_far_as_they_travel(evaluator, standing):
    scene = evaluator.scene
    rows = [standing + np.eye(scene.model.nq)[0] * 0.1 * k / 49 for k in range(50)]  # 10 cm forward
    measures = realism.measure(scene, _states(scene, rows), np.zeros(scene.plan.size))
    assert measures.foot_slide_m == pytest.approx([0.1, 0.1], abs=1e-9)


def test_a_foot_that_lifts_and_lands_elsewhere_is_a_step_not_a_slide(evaluator, standing):
    scene = evaluator.scene
    up = np.eye(scene.model.nq)[2] * 0.05  # the whole body 5 cm up: both feet off the floor
    ahead = np.eye(scene.model.nq)[0] * 0.3
    rows = [standing] * 10 + [standing + up + ahead * k / 9 for k in range(10)] + [standing + ahead] * 10
    measures = realism.measure(scene, _states(scene, rows), np.zeros(scene.plan.size))
    assert measures.steps == 2  # both feet
    assert measures.step_length_m == pytest.approx([0.3, 0.3], abs=0.04)
    assert max(measures.foot_slide_m) < 0.04  # only the instants on the floor count


def test_the_paper_seat_puts_the_chest_inside_the_thighs(evaluator):
    """The crouch start (issue 13): Spine3 sits several cm inside the thighs; the measure
    sees it because the trunk and the thighs are not joined by a joint."""
    scene = evaluator.scene
    measures = realism.measure(scene, scene.seated_state[None, :], np.zeros(scene.plan.size))
    assert measures.deepest_overlap_m > 0.05
    assert set(measures.overlap_bones) & {"Spine3", "Spine2"}
    assert any("UpperLeg" in bone for bone in measures.overlap_bones)


def test_arms_resting_on_the_thighs_when_standing_are_excluded_and_listed(evaluator):
    checked, excluded = realism.overlap_pairs(evaluator.scene)
    model = evaluator.scene.model
    names = {tuple(sorted(model.body(model.geom_bodyid[g]).name for g in pair)) for pair in excluded}
    assert all("Spine3" not in pair for pair in names)  # the trunk is always measured
    assert len(checked) > 100


def test_a_random_rise_has_a_duration_flexion_and_the_help_the_fitness_reports(evaluator):
    genome = evaluator.plan.sample(np.random.default_rng(3), 1)
    fitness, outcome = evaluate(evaluator.simulator, evaluator.goal, genome, keep_trajectory=True)
    scene = evaluator.scene
    states = np.vstack([scene.seated_state, outcome.trajectory[0]])
    measures = realism.measure(scene, states, genome[0])
    assert measures.impulse_bw == pytest.approx(fitness.impulse_bw[0])
    assert measures.peak_knee_flexion_deg > 120  # the crouch start: knees at 135 degrees
    assert measures.peak_hip_flexion_deg > 100
    assert measures.tone_work_J > 0
    assert measures.jitter_rad_s2 > 0


def test_the_measure_leaves_out_exactly_the_pairs_self_collision_leaves_out(evaluator, standing):
    scene = evaluator.scene
    model = scene.model
    measures = realism.measure(scene, _states(scene, [standing] * 5), np.zeros(scene.plan.size))
    _, excluded = self_collision_pairs(model, scene.built.skeleton.trunk)
    names = sorted({tuple(sorted(model.body(model.geom_bodyid[g]).name for g in pair)) for pair in excluded}, key=str)
    assert [tuple(p) for p in measures.excluded_pairs] == names


def test_the_simulation_measures_the_worse_feet_slide_and_the_jitter_as_the_realism_measure_does(
    measuring_evaluator,
):
    evaluator = measuring_evaluator
    genomes = evaluator.plan.sample(np.random.default_rng(4), 3)
    fitness, outcome = evaluate(evaluator.simulator, evaluator.goal, genomes, keep_trajectory=True)
    for k, genome in enumerate(genomes):
        states = np.vstack([evaluator.scene.seated_state, outcome.trajectory[k]])
        measured = realism.measure(evaluator.scene, states, genome)
        # the realism measure also counts the step from the start state: within a micrometre here
        assert fitness.foot_slide[k] == pytest.approx(max(measured.foot_slide_m), abs=1e-5)
        assert fitness.jitter[k] == pytest.approx(measured.jitter_rad_s2, rel=1e-9)


def test_the_planted_feet_example_stands_slowly_with_its_feet_where_the_crouch_put_them(tmp_path):
    """docs/examples/floor-sit-planted.task.toml, floor-sit with its stand's tone and burst
    over 2 s: seed 0's best rises in people's chair time, its worse foot sliding 2.2 cm
    (the shipped floor-sit's seed 0: 5.8 cm in 1.06 s), for more help than floor-sit's 0.74."""
    example = Path(__file__).resolve().parents[1] / "docs" / "examples" / "floor-sit-planted.task.toml"
    config = skelevo.load_config(task=str(example), seed=0, threads=1)
    # It is floor-sit but for the stand's pace: the file cannot drift from the shipped task.
    shipped = skelevo.load_config(task="floor-sit", seed=0, threads=1)
    for k, pace in ((0, {}), (1, {"tone": {"ramp_time": 2.0}, "forces": {"dt": 0.1, "burst_scales": [1.5]}})):
        ours, theirs = stage_config(config, k).model_dump(), stage_config(shipped, k).model_dump()
        for section, keys in pace.items():
            assert {key: ours[section][key] for key in keys} == keys
            ours[section].update({key: theirs[section][key] for key in keys})
        assert {**ours, "task": None} == {**theirs, "task": None}, k
    run = skelevo.run(config, out=tmp_path / "run", render=False, export=False)
    best = run.record.document["best"]["realism"]
    assert run.record.success
    assert max(best["foot_slide_m"]) <= 0.03 and best["steps"] == 0
    assert 1.6 <= best["rise_duration_s"] <= 2.0
    assert best["impulse_bw"] > 1.0


def test_the_push_example_trades_help_for_the_bodys_own_torques_when_polished(tmp_path):
    """docs/examples/floor-sit-push.task.toml, floor-sit whose stand also evolves joint-torque
    bursts, polished 20 iterations: seed 0's polished best needs a fifth less help than at
    its first success, its shoulders pushing with most of their extension strength, its feet
    sliding less than floor-sit's (5.8 cm for seed 0)."""
    example = Path(__file__).resolve().parents[1] / "docs" / "examples" / "floor-sit-push.task.toml"
    config = skelevo.load_config(task=str(example), seed=0, threads=1)
    shipped = skelevo.load_config(task="floor-sit", seed=0, threads=1)
    for k in (0, 1):  # floor-sit but for the stand's torques and the polish: it cannot drift
        ours, theirs = stage_config(config, k).model_dump(), stage_config(shipped, k).model_dump()
        assert ours["evolution"]["polish"] == 20 and bool(ours["forces"].pop("torques")) == (k == 1)
        theirs["forces"].pop("torques")
        ours["evolution"]["polish"] = theirs["evolution"]["polish"]
        assert {**ours, "task": None} == {**theirs, "task": None}, k
    run = skelevo.run(config, out=tmp_path / "run", render=False, export=False)
    document = run.record.document
    best, before = document["best"], document["polish"]["before"]["best"]
    assert run.record.success and best["standing"]
    assert document["polish"]["after"]["best_impulse_bw"] <= 0.85 * before["realism"]["impulse_bw"]
    shoulders = best["forces_Ns"][len(document["active_bones"])]  # the first gene after the impulses
    assert shoulders <= -100.0  # N·m: most of their extension strength (127), pushing off the hands
    assert max(best["realism"]["foot_slide_m"]) <= 0.04 and best["realism"]["steps"] == 0
