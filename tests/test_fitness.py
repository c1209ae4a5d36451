import mujoco
import numpy as np
import pytest

from skelevo.fitness import distance_to_box, score
from skelevo.model import pose_qpos
from skelevo.simulation import Outcome


def _outcome_at(scene, goal, qpos, peak_com=None, peak_foot_lift=0.0, settled=True):
    """The outcome of a skeleton that ends static in the pose qpos, placed at the goal."""
    model = scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    sensors = data.sensordata.copy()[None, :]
    com = sensors[0, scene.built.sensors.com][2]
    return Outcome(
        final_sensors=sensors,
        peak_com=np.array([com if peak_com is None else peak_com]),
        peak_foot_lift=np.array([peak_foot_lift]),
        settled=np.array([settled]),
        end_time=np.array([10.0]),
        diverged=np.array([False]),
    )


@pytest.fixture(scope="module")
def standing_qpos(evaluator):
    qpos = pose_qpos(evaluator.scene.built, {})  # feet centred at x = y = 0
    qpos[:2] += evaluator.goal.origin  # ... moved to where the seated feet were
    return qpos


def _score(evaluator, outcome):
    return score(evaluator.scene, evaluator.goal, np.zeros((1, evaluator.plan.size)), outcome)


def test_distance_to_a_box_is_zero_inside_and_euclidean_outside():
    lower, upper = np.zeros(3), np.ones(3)
    points = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [2.0, 2.0, 0.5]])
    assert np.allclose(distance_to_box(points, lower, upper), [0.0, 1.0, np.sqrt(2)])


def test_standing_static_inside_every_box_gives_zero_fitness(evaluator, standing_qpos):
    fit = _score(evaluator, _outcome_at(evaluator.scene, evaluator.goal, standing_qpos))
    assert fit.psi[0] == 0.0 and fit.standing[0]


def test_a_foot_lifted_off_b1_gives_positive_fitness_even_above_the_box(evaluator, standing_qpos):
    qpos = standing_qpos.copy()
    qpos[evaluator.scene.built.hinge_qpos["L-Hip"][0]] = np.radians(40)  # left thigh raised
    qpos[evaluator.scene.built.hinge_qpos["L-Knee"][0]] = np.radians(60)
    fit = _score(evaluator, _outcome_at(evaluator.scene, evaluator.goal, qpos))
    assert fit.psi1[0] > 0.05 and not fit.standing[0]


def test_a_sitting_skeleton_misses_the_hip_and_head_boxes(evaluator):
    scene = evaluator.scene
    data = mujoco.MjData(scene.model)
    mujoco.mj_setState(scene.model, data, scene.seated_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    fit = _score(evaluator, _outcome_at(scene, evaluator.goal, data.qpos.copy()))
    assert fit.psi2[0] > 0.5 and fit.psi3[0] > 0.5


def test_a_thrown_body_that_lands_on_its_feet_does_not_count_as_standing(evaluator, standing_qpos):
    thrown = _outcome_at(evaluator.scene, evaluator.goal, standing_qpos, peak_com=3.0)
    fit = _score(evaluator, thrown)
    assert fit.psi1[0] == fit.psi2[0] == fit.psi3[0] == 0.0
    assert fit.psi[0] > 1.5 and not fit.standing[0] and fit.reason(0) == "thrown"


def test_a_hop_that_lifts_a_foot_more_than_ten_centimetres_does_not_count(evaluator, standing_qpos):
    hop = _outcome_at(evaluator.scene, evaluator.goal, standing_qpos, peak_foot_lift=0.15)
    assert not _score(evaluator, hop).standing[0]


def test_a_skeleton_that_never_settled_does_not_stand(evaluator, standing_qpos):
    restless = _outcome_at(evaluator.scene, evaluator.goal, standing_qpos, settled=False)
    fit = _score(evaluator, restless)
    assert fit.psi[0] > 0 and not fit.standing[0]
