"""The start-pose finder: named parts down, no bones through each other, at rest after settling."""

import copy
import itertools
import json

import mujoco
import numpy as np
import pytest

import skelevo
from skelevo.anthropometry import generate, to_toml
from skelevo.cli import main
from skelevo.config import PoseConfig, load_config, with_overrides
from skelevo.errors import ConfigError
from skelevo.initial_pose import make_initial_pose
from skelevo.model import build_model, pose_qpos, self_collision_pairs
from skelevo.motion import open_run
from skelevo.parts import PartReader
from skelevo.simulation import _quiet_mujoco_log
from skelevo.skeleton import load_skeleton
from skelevo.start_pose import CONTACTS, BodyParts, find_start_pose

GENERATED = {  # name: (stature m, mass kg, sex)
    "female-1.70m-65kg": (1.70, 65.0, "female"),
    "male-1.65m-60kg": (1.65, 60.0, "male"),
    "male-1.90m-95kg": (1.90, 95.0, "male"),
}
BODIES = ["adult-male", "adult-female", "adult-male-neck", *GENERATED]
POSTURES = ["floor-sit", "supine", "prone", "crouch"]
PENETRATION = 0.006  # m a pair may overlap beyond its overlap standing (the finder's tolerance, and 1 mm)


@pytest.fixture(scope="module")
def bodies(tmp_path_factory):
    """Returns skeleton name or path per body name."""
    _quiet_mujoco_log()
    folder = tmp_path_factory.mktemp("bodies")
    out = {name: name for name in BODIES if name not in GENERATED}
    for name, (stature, mass, sex) in GENERATED.items():
        path = folder / f"{name}.skeleton.toml"
        path.write_text(to_toml(generate(stature, mass, sex, name=name)))
        out[name] = str(path)
    return out


@pytest.fixture(scope="module")
def found(bodies):
    """Returns (config, built model, found pose) per (body, posture), found once."""
    cache = {}

    def get(body, posture, self_collision=False):
        if (body, posture, self_collision) not in cache:
            config = load_config(skeleton=bodies[body])
            config = with_overrides(config, {"physics": {"self_collision": self_collision}}, "test")
            built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
            cache[body, posture, self_collision] = (config, built, find_start_pose(built, config, posture))
        return cache[body, posture, self_collision]

    return get


def _floor_touching_bodies(model, data):
    """Returns the names of the bodies MuJoCo finds in contact with the floor."""
    floor = model.geom("floor").id
    touching = set()
    for c in data.contact[: data.ncon]:
        if floor in (c.geom1, c.geom2):
            other = c.geom2 if c.geom1 == floor else c.geom1
            touching.add(model.body(model.geom_bodyid[other]).name)
    return touching


def _self_contacts(model, qpos):
    """Returns {(geom1, geom2): distance} of the body's geoms touching each other at qpos
    (m, negative = penetration), from MuJoCo's own collision pass on a copy of the model
    with self-collision on; MuJoCo leaves out pairs of a body and its parent (bodies
    welded to a parent, like the hip bones to the pelvis, count as that parent)."""
    model = copy.copy(model)
    body = model.geom_bodyid != 0
    model.geom_contype[body] |= 4
    model.geom_conaffinity[body] |= 4
    model.body_contype[1:] |= 4  # the broad phase reads the bodies' unions of their geoms' bits
    model.body_conaffinity[1:] |= 4
    model.geom_margin[:] = 0.0
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    out = {}
    for c in data.contact[: data.ncon]:
        if body[c.geom1] and body[c.geom2]:
            pair = (min(c.geom1, c.geom2), max(c.geom1, c.geom2))
            out[pair] = min(out.get(pair, 0.0), c.dist)
    return out


SOLID = [(body, posture, True) for body in ("adult-male", "adult-female", "female-1.70m-65kg") for posture in POSTURES]


@pytest.mark.parametrize(
    "body, posture, self_collision", [(b, p, False) for b, p in itertools.product(BODIES, POSTURES)] + SOLID
)
def test_the_found_start_puts_its_parts_down_overlaps_no_bones_and_rests(found, body, posture, self_collision):
    config, built, start = found(body, posture, self_collision)
    model = built.model
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, start.settled_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)

    # Every named part is within 2 cm of the floor, and MuJoCo finds it touching.
    assert set(start.contacts_reached) == set(CONTACTS[posture])
    assert max(start.contacts_reached.values()) <= 0.02
    parts, touching = BodyParts(built), _floor_touching_bodies(model, data)
    for part in CONTACTS[posture]:
        for item in parts.items(part):
            ids = model.site_bodyid if item.kind == "sites" else model.geom_bodyid
            assert model.body(ids[item.ids[0]]).name in touching, f"{item.label} does not touch the floor"

    # No two bones pass into each other more than they do standing (the shapes of a hand
    # and a thigh touch there), in the pose as placed and after settling; in the crouch
    # the trunk may press into the legs by up to 5 cm (a belly on the thighs), unless the
    # two bones collide: then it settles on their surface.
    standing = _self_contacts(model, model.qpos0)
    placed = pose_qpos(built, start.pose.joints, start.pose.root_pitch)
    trunk = {b.name for b in parts.trunk}
    legs = {b.name for b in (*parts.bones("hip"), *parts.bones("knee"))}
    colliding = set(self_collision_pairs(model, built.skeleton.trunk)[0]) if self_collision else set()
    for qpos, settled in ((placed, False), (data.qpos.copy(), True)):
        for pair, dist in _self_contacts(model, qpos).items():
            names = {model.body(model.geom_bodyid[g]).name for g in pair}
            stopped = settled and pair in colliding
            pressed = posture == "crouch" and not stopped and names & trunk and names & legs
            soft = 0.05 if pressed else 0.0
            assert dist >= standing.get(pair, 0.0) - PENETRATION - soft, f"{names} overlap by {-dist:.3f} m"

    # At rest: the tone holding the pose, the root stays put for three more seconds.
    data.ctrl[:] = placed[built.actuator_of_qpos]
    root, speeds = data.qpos[:3].copy(), []
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        speeds.append(np.abs(data.qvel[:6]).max())
    assert max(speeds) < config.physics.static_speed
    assert np.linalg.norm(data.qpos[:3] - root) < 0.02


@pytest.mark.parametrize("body", BODIES)
def test_lying_face_down_the_legs_are_a_little_apart_not_spread(found, body):
    # Unbounded, the search spread adult-female's legs 28 degrees each to put the knees down
    # (a frog's pose; 7 degrees puts them down too), and a rig spread so never rolled over.
    _, built, start = found(body, "prone", True)
    for hip in ("L-Hip", "R-Hip"):
        assert abs(start.pose.joints[hip][1]) <= 15.0
    assert set(start.contacts_reached) == {"trunk", "head", "knees"}


def test_the_search_is_deterministic(found):
    config, built, first = found("adult-female", "floor-sit")
    again = find_start_pose(built, config, "floor-sit")
    assert again.pose == first.pose
    assert np.array_equal(again.settled_state, first.settled_state)


def test_the_found_pose_as_the_seated_pose_starts_every_evaluation_from_the_found_state(found):
    config, built, start = found("male-1.65m-60kg", "floor-sit")
    placed = with_overrides(config, {"poses": {"seated": start.pose.model_dump(), "reach": "placed"}}, "test")
    assert np.array_equal(make_initial_pose(built, placed).seated_state, start.settled_state)


def test_a_pose_given_instead_of_a_posture_name_is_completed_and_searched_from(found):
    config, built, named = found("adult-male", "supine")
    arms_out = {side: [0.0, 10.0, 0.0] for side in ("L-Shoulder", "R-Shoulder")}  # clear of the hips
    given = find_start_pose(built, config, PoseConfig(root_pitch=-90.0, joints=arms_out), ["back", "buttocks", "heels"])
    assert set(given.pose.joints) == set(named.pose.joints)
    assert max(given.contacts_reached.values()) <= 0.02
    with pytest.raises(ConfigError, match=r"^start\.pose\.joints: unknown joint 'Tail'"):
        find_start_pose(built, config, PoseConfig(joints={"Tail": [1.0]}), ["back"])


def test_a_slim_body_whose_head_props_its_chest_lies_supine_with_the_chin_a_little_tucked(found, tmp_path):
    # The male of 1.90 m and 70 kg: the back of his head lies 4 mm behind his chest's, so
    # with the neck straight his back stays 12 mm up. The neck is searched last, only then.
    path = tmp_path / "slim.skeleton.toml"
    path.write_text(to_toml(generate(1.90, 70.0, "male", name="slim")))
    config = load_config(skeleton=str(path), task="supine")
    built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
    start = find_start_pose(built, config, "supine", ["back", "buttocks", "heels"])
    assert max(start.contacts_reached.values()) <= config.fitness.ground_tolerance
    neck = BodyParts(built).joints["neck"]
    assert sum(start.pose.joints[name][0] for name in neck) > 0.0  # flexed: the head rolls onto its back
    _, built, usual = found("adult-male", "supine")  # a body that lies down without it keeps its neck straight
    assert all(usual.pose.joints[name][0] == 0.0 for name in BodyParts(built).joints["neck"])


def test_parts_and_joints_come_from_the_roles_and_the_tree_whatever_the_topology(found):
    for body in ("adult-male", "adult-male-neck"):
        parts = BodyParts(found(body, "supine")[1])
        assert [b.name for b in parts.hands] == ["L-Hand", "R-Hand"]
        assert parts.chest.name == "Spine3"
        assert parts.joints["knee"] == ("L-Knee", "R-Knee")
        assert parts.joints["spine"] == ("Spine2", "Spine3")
    assert BodyParts(found("adult-male-neck", "supine")[1]).joints["neck"] == ("Neck", "Head")


def test_contacts_no_body_can_put_down_are_one_clear_error_naming_start_contacts(found):
    config, built, _ = found("adult-male", "prone")
    with pytest.raises(ConfigError, match=r"^start\.contacts: cannot put trunk, heels down from prone"):
        find_start_pose(built, config, "prone", ["trunk", "heels"])  # face down, heels on the floor
    with pytest.raises(ConfigError, match=r"^start\.contacts: unknown part 'elbow'; parts are feet, heels"):
        find_start_pose(built, config, "prone", ["trunk", "elbow"])
    with pytest.raises(ConfigError, match=r"^start\.posture: unknown posture 'kneel'"):
        find_start_pose(built, config, "kneel", ["knees"])
    with pytest.raises(ConfigError, match=r"^start\.contacts: name at least one part"):
        find_start_pose(built, config, "prone", [])


@pytest.mark.parametrize("posture", ["supine", "prone"])
def test_a_start_and_a_stage_goal_read_a_part_the_same_way(found, posture):
    # What the finder put down, a stage goal's contacts (skelevo.parts) find on the floor.
    config, built, start = found("adult-male", posture)
    reader = PartReader(built)
    data = mujoco.MjData(built.model)
    mujoco.mj_setState(built.model, data, start.settled_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    reader.pose(data.qpos)
    for part, height in start.contacts_reached.items():
        assert reader.floor_gaps(part).max() == pytest.approx(height, abs=1e-9) or height == 0.0
        assert reader.floor_gaps(part).max() <= config.fitness.ground_tolerance


QUICK_FLOOR_SIT = """\
task = "floor-sit"
seed = 0
threads = 1
[evolution]
population = 4
max_iterations = 1
"""


def test_a_task_with_a_start_runs_from_the_start_found_and_records_it_in_the_run_directory(tmp_path):
    config_path = tmp_path / "quick.toml"
    config_path.write_text(QUICK_FLOOR_SIT)
    out = tmp_path / "run"
    code = main(["run", "--config", str(config_path), "--out", str(out), "--no-render", "--no-export"])
    assert code in (0, 1) and (out / "result.json").is_file()  # ran to its end (1: one iteration was not enough)

    config = load_config(config_path)
    built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
    start = find_start_pose(built, config, config.start.posture, config.start.contacts)
    recorded = json.loads((out / "start_pose.json").read_text())
    assert recorded == start.record()
    assert set(recorded["contacts_m"]) == {"buttocks", "heels", "hands"}
    assert max(recorded["contacts_m"].values()) <= config.fitness.ground_tolerance and recorded["tries"] > 0
    assert np.array_equal(np.load(out / "seated_state.npy"), start.settled_state)  # the run began there

    # A replay regenerates the start and refuses a run directory whose found start differs.
    open_run(out, stage=0)[1].close()
    recorded["joints_deg"]["L-Knee"] = [1.0]
    (out / "start_pose.json").write_text(json.dumps(recorded))
    with pytest.raises(ConfigError, match="start_pose.json: differs from the start pose found now; cannot replay"):
        open_run(out, stage=0)


@pytest.mark.parametrize("task, stage, budget", [("floor-sit", "crouch", 15), ("prone", "roll", 15)])
def test_the_first_stage_from_a_found_start_is_learned(tmp_path, task, stage, budget):
    # Seed 0, the paper's population, only the first stage: every skeleton reaches its goal
    # within the budget of iterations.
    overrides = {"seed": 0, "threads": 1, "evolution": {"max_iterations": budget}}
    config = with_overrides(load_config(task=task), overrides, "test")
    first = config.model_copy(update={"stages": config.stages[:1]})
    assert first.stages[0].name == stage
    record = skelevo.run(first, out=tmp_path / "run", render=False, export=False).record
    assert record.stages[0].success and record.stages[0].iterations <= budget


def test_a_task_whose_start_cannot_be_put_down_is_one_line_naming_its_file_key_and_line(tmp_path, capsys):
    task = tmp_path / "face-down.task.toml"
    task.write_text('description = "heels down face down"\n[start]\nposture = "prone"\ncontacts = ["trunk", "heels"]\n')
    out = tmp_path / "run"
    assert main(["run", "--task", str(task), "--out", str(out), "--threads", "1", "--no-render"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"skelevo: error: {task}: start.contacts (line 4): cannot put trunk, heels down from prone")
    assert err.count("\n") == 1 and not out.exists()
