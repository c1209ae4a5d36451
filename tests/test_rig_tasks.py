"""The shipped tasks on bodies imported from third-party rigs (``make assets``): what the
physics must do for each fix that made a task run on a rig (issue 12, item 2)."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import require_tool

from skelevo.evaluator import Evaluator, evaluate
from skelevo.experiment import load_config
from skelevo.fitness import distance_to_box
from skelevo.model import build_model
from skelevo.rigs import import_rig
from skelevo.skeleton import load_skeleton
from skelevo.stages import settled_end, stage_config, stage_evaluator
from skelevo.start_pose import BodyParts, find_start_pose, free_angles

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "tests" / "assets"
CMU = ASSETS / "bvh" / "01_01.bvh"
FIGURE = ASSETS / "gltf" / "RiggedFigure" / "RiggedFigure.gltf"
FIGURE_MAP = ROOT / "docs" / "examples" / "RiggedFigure.map.toml"


@pytest.fixture(autouse=True)
def assets():
    require_tool("the third-party rigs", (ASSETS / ".fetched").is_file(), "make assets")


@pytest.fixture(scope="module")
def cmu(tmp_path_factory):
    """Returns the CMU rig's skeleton file at 1.70 m (its units say nothing)."""
    path = tmp_path_factory.mktemp("cmu") / "cmu.skeleton.toml"
    path.write_text(import_rig(CMU, stature=1.7)[0])
    return str(path)


def _settled_start(skeleton, task):
    """Returns (model, data at the found start after settling, the found start)."""
    config = load_config(task=task, skeleton=skeleton)
    built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
    assert len(free_angles(BodyParts(built))) == 11  # its legs are not mirror images: each searched
    start = find_start_pose(built, config, config.start.posture, config.start.contacts, seat=config.start.seat)
    model, data = built.model, mujoco.MjData(built.model)
    mujoco.mj_setState(model, data, start.settled_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    return model, data, start


def _on_the_floor(model, data):
    """Returns the names of the bodies MuJoCo finds touching the floor."""
    floor = model.geom("floor").id
    return {
        model.body(model.geom_bodyid[c.geom2 if c.geom1 == floor else c.geom1]).name
        for c in data.contact[: data.ncon]
        if floor in (c.geom1, c.geom2)
    }


def test_the_cmu_rig_with_unequal_legs_lies_supine_with_back_buttocks_and_both_heels_down(cmu):
    model, data, start = _settled_start(cmu, "supine")

    # Every part down after settling (the search over both legs at once stalled with the
    # back 13 mm up).
    assert set(start.contacts_reached) == {"back", "buttocks", "heels"}
    assert max(start.contacts_reached.values()) <= 0.002
    touching = _on_the_floor(model, data)
    assert {"Spine3", "L-Foot", "R-Foot"} <= touching and touching & {"L-Hip", "R-Hip"}
    # Lying on the back: the chest's forward axis points up.
    assert data.xmat[model.body("Spine3").id].reshape(3, 3)[2, 0] > 0.95


def test_the_cmu_rig_lies_prone_with_chest_head_and_knees_down_and_no_hand_in_a_thigh(cmu):
    model, data, start = _settled_start(cmu, "prone")

    # Every part down after settling, no two bones pressed together (the direct search's
    # poses let a hand sink 4-8 mm too far onto the spread thigh as the body settled).
    assert set(start.contacts_reached) == {"trunk", "head", "knees"}
    assert max(start.contacts_reached.values()) <= 0.002
    assert start.overlap <= 0.006  # m, the finder's tolerance and slack
    assert {"Spine3", "Head", "L-UpperLeg", "R-UpperLeg"} <= _on_the_floor(model, data)
    # The legs a little apart (unbounded, the search spread them 31 degrees each and the
    # rig never rolled over from there).
    assert all(abs(start.pose.joints[hip][1]) <= 15.0 for hip in ("L-Hip", "R-Hip"))
    # Face down: the chest's forward axis points at the floor.
    assert data.xmat[model.body("Spine3").id].reshape(3, 3)[2, 0] < -0.95


@pytest.fixture(scope="module")
def figure(tmp_path_factory):
    """Returns the Khronos figure's skeleton file (19 unnamed joints, its mapping file)."""
    path = tmp_path_factory.mktemp("figure") / "figure.skeleton.toml"
    path.write_text(import_rig(FIGURE, map_file=FIGURE_MAP)[0])
    return str(path)


def test_the_cmu_rigs_short_belly_folds_at_the_chair_as_a_shipped_bodys_does(cmu):
    # The rig's belly segment is 11 cm: its chest box reaches its pelvis box at 60 degrees of
    # spine flexion. With the two boxes colliding its chair start leaned 59 degrees (of the
    # posture's 80) and it never rose; the trunk's bones are now no contact pair (the belly
    # folds), and the start leans as far as the spine's other limits let it.
    model, data, start = _settled_start(cmu, "chair")
    spine = start.pose.joints["Spine2"][0] + start.pose.joints["Spine3"][0]
    assert spine > 70.0
    pelvis, chest = model.body("Spine1").id, model.body("Spine3").id
    pairs = {frozenset(model.geom_bodyid[[g1, g2]]) for g1, g2 in zip(model.pair_geom1, model.pair_geom2, strict=True)}
    assert model.npair > 0 and frozenset({pelvis, chest}) not in pairs
    # and it rests there, the feet on the floor
    assert {"L-Foot", "R-Foot"} <= _on_the_floor(model, data)


def test_the_khronos_figures_own_crouch_meets_the_crouch_stage_goal_of_every_task(figure):
    # The crouch stage's key pose is found for the body (feet flat, hands down, at rest);
    # the figure's legs (42 % of its stature) put its hip centres there at 0.182 of its
    # standing hip height, under the goal's 0.19 as first written: no vector could reach it.
    config = load_config(task="floor-sit", skeleton=figure)
    with stage_evaluator(config, 0, threads=1) as evaluator:
        scene, goal = evaluator.scene, evaluator.goal
        built = scene.built
        stage = stage_config(config, 0)
        key = find_start_pose(built, stage, "crouch", ["feet", "hands"])
        qpos = key.settled_state[1 : 1 + scene.model.nq]
        goal.reader.pose(qpos)
        for part, (lo, hi) in goal.regions.items():
            assert distance_to_box(goal.reader.points(part), lo, hi).max() == 0.0, part
        for part in goal.contacts:
            assert goal.reader.floor_gaps(part).max() <= goal.tolerance, part
        hips = goal.reader.points("hips")[..., 2].mean()
        assert 0.17 < hips / built.standing_hip_height < 0.19  # the figure's crouch is that deep

    # Every task's crouch stage asks the same of the hips.
    crouches = []
    for task in ("floor-sit", "supine", "prone"):
        stages = load_config(task=task, skeleton=figure).stages
        crouches.append(next(s for s in stages if s.name == "crouch").goal.regions()["hips"])
    assert all(c == crouches[0] for c in crouches)


MIXAMO = ASSETS / "bvh" / "test_freebvh.bvh"
# A roll the Mixamo rig's seed 0 learned (R-Clavicle, R-Hip, R-UpperArm, N·s per impulse).
MIXAMO_ROLL = [4.659, 6.812, 10.688]


def _rolled(skeleton, task, genome):
    """Returns (reached the roll's goal, the chest's forward axis' height component at the
    end: -1 face down, 0 on the side, +1 on the back) of one roll."""
    config = load_config(task=task, skeleton=skeleton, threads=1)
    with Evaluator(config, threads=1) as evaluator:
        fitness, outcome = evaluate(evaluator.simulator, evaluator.goal, np.array([genome]))
        model = evaluator.scene.model
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, outcome.final_state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(model, data)
        return bool(fitness.standing[0]), float(data.xmat[model.body("Spine3").id].reshape(3, 3)[2, 0])


def test_a_rig_rolls_onto_its_back_with_its_arms_overhead_and_stalls_with_them_at_its_sides(tmp_path):
    skeleton = tmp_path / "mixamo.skeleton.toml"
    skeleton.write_text(import_rig(MIXAMO)[0])

    # The shipped roll: both shoulders flexed 170 degrees in the roll's key pose, the bones
    # colliding with each other. The arms swing overhead as it turns, and it lands on its
    # back, heels down, within the roll's rise and foot-lift limits (the roll's goal).
    shipped = (ROOT / "src" / "skelevo" / "data" / "tasks" / "prone.task.toml").read_text()
    overhead = "key_pose = { joints = { L-Shoulder = [170.0, 0.0, 0.0], R-Shoulder = [170.0, 0.0, 0.0] } }"
    solid = "self_collision = true\n"
    assert overhead in shipped and shipped.count(solid) == 1
    reached, facing = _rolled(str(skeleton), "prone", MIXAMO_ROLL)
    assert reached and facing > 0.95

    # The same pushes with the arms at the sides (prone's roll before solid bodies). Without
    # solid bodies it stops on its side, tipped toward its face (its lower arm and hip,
    # behind its centre of mass, hold it there); with them it stays face down.
    sides = shipped.replace(overhead, "key_pose = { joints = {} }")
    for collide, (low, high) in ((False, (-0.7, 0.0)), (True, (-1.0, -0.9))):
        task = tmp_path / f"arms-at-sides-{collide}.task.toml"
        task.write_text(sides.replace(solid, f"self_collision = {str(collide).lower()}\n"))
        reached, facing = _rolled(str(skeleton), str(task), MIXAMO_ROLL)
        assert not reached and low < facing < high, (collide, facing)


# The CMU rig at 1.75 m (`skelevo skeleton --from 01_01.bvh`, its units unknown), supine,
# seed 0: the best sit and the best crouch it learned (N·s per impulse of each active bone).
CMU_SIT = [2.9404943647579467, 1.2454537334030726, 0.18915174748626865, 0.5112380625003329, 2.902011587627667,
           3.2005357425025336, 2.281966666873983, 2.65063317374719, 2.0928911558972727, 3.2675015675439814,
           2.909763301785228]  # fmt: skip
CMU_CROUCH = [2.120421714785011, 4.1498717686641795, 4.904085061056984, 3.131668858294536, 0.7832104568290605,
              1.482195454778204, 0.5601188583787349, 1.9915271372526522, 2.0271366772112276, 1.518241547107321,
              2.744642653560803]  # fmt: skip


def test_a_long_legged_rig_rocks_onto_its_feet_into_the_crouch_which_may_lift_it_ten_centimetres(tmp_path):
    """The CMU rig's legs are 0.58 of its stature (de Leva 0.53): rocking from the sit onto
    its feet lifts its centre of mass more than 5 cm above the crouch it settles in, the
    stand's no-throw limit, which failed its supine and prone crouches until stop 28. The
    crouch stages of supine and prone allow 10 cm; floor-sit's, the default experiment's, 5."""
    skeleton = tmp_path / "cmu.skeleton.toml"
    skeleton.write_text(import_rig(CMU)[0])
    config = load_config(task="supine", skeleton=str(skeleton), threads=1)
    assert [s.name for s in config.stages] == ["sit", "crouch", "stand"]
    with Evaluator(stage_config(config, 0), threads=1) as sit:
        start = settled_end(sit, np.array(CMU_SIT), config.stages[0].hand_over)
    crouch_config = stage_config(config, 1)
    assert crouch_config.fitness.max_com_rise == 0.10
    with Evaluator(crouch_config, threads=1, start=start) as crouch:
        fitness, _ = evaluate(crouch.simulator, crouch.goal, np.array([CMU_CROUCH]))
    rise = fitness.peak_com[0] - fitness.final_com[0]
    assert fitness.standing[0] and fitness.psi[0] == 0.0  # in the crouch: hips in their band, feet and hands down
    assert 0.05 < rise <= 0.10
    assert stage_config(load_config(task="floor-sit"), 0).fitness.max_com_rise == 0.05


def test_the_khronos_figure_stands_from_the_papers_crouch_with_its_own_joint_torques(figure, tmp_path):
    # From the paper's hand-set crouch the figure's random vectors rock it back off its feet:
    # 0 of 60 stand, and no seed of 0-7 in 40 iterations. With the joint-torque genes of
    # docs/examples/joint-torques.toml, 2 of 60 and 8 of 8 seeds; seed 1 in 10 iterations.
    import skelevo

    example = ROOT / "docs" / "examples" / "joint-torques.toml"
    config = load_config(example, task="crouch", skeleton=figure, seed=1, threads=1)
    assert list(config.forces.torques) == ["Shoulder:0", "Elbow:0", "Spine2:0", "Hip:0", "Knee:0", "Ankle:0"]
    run = skelevo.run(config, out=tmp_path / "run", render=False, export=False)
    assert run.record.success and run.record.iterations <= 20
