import mujoco
import numpy as np

from skelevo.config import PhysicsConfig, ToneConfig
from skelevo.model import build_model, self_collision_pairs
from skelevo.skeleton import load_skeleton


def _built():
    return build_model(load_skeleton(), PhysicsConfig(), ToneConfig())


def test_the_model_has_one_body_per_bone_and_the_skeleton_total_mass():
    built = _built()
    assert built.model.nbody == 21  # world + 20 bones
    assert abs(built.model.body_subtreemass[built.body_ids[0]] - 73.0) < 1e-6


def test_the_model_groups_its_hinges_into_the_sixteen_joints_of_table_one():
    built = _built()
    model = built.model
    names = {model.joint(j).name.split(":")[0] for j in range(model.njnt)}
    assert len(names) == 16
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE


def test_every_hinge_carries_the_armature_the_physics_gives_and_the_root_none():
    assert np.allclose(_built().model.dof_armature[6:], 0.01)  # the default, as before the key existed
    model = build_model(load_skeleton(), PhysicsConfig(armature=0.05), ToneConfig()).model
    assert np.allclose(model.dof_armature[6:], 0.05) and np.allclose(model.dof_armature[:6], 0.0)


def test_the_standing_pose_is_one_seventy_five_tall_with_the_hip_at_leg_length():
    built = _built()
    data = mujoco.MjData(built.model)
    mujoco.mj_forward(built.model, data)
    head = built.model.geom_bodyid == built.model.body("Head").id
    top = max(data.geom_xpos[g, 2] + built.model.geom_size[g, 0] for g in np.flatnonzero(head))
    assert abs(top - 1.75) < 0.01
    soles = data.sensordata[built.sensors.soles].reshape(-1, 3)
    assert np.allclose(soles[:, 2], 0.0, atol=1e-9)
    assert abs(data.site("L-Hip:centre").xpos[2] - 0.935) < 1e-9
    assert 0.95 < built.standing_com_height < 1.05  # about 57 % of stature


def test_every_drive_is_bounded_by_the_skeleton_strength():
    built = _built()
    model = built.model
    knee = model.actuator("L-Knee:0")
    assert list(model.actuator_forcerange[knee.id]) == [-204.0, 109.0]
    assert model.actuator_forcelimited.all()


# The crouch's fold (the default task's start pose): hips and knees flexed, the spine bent
# forward, which puts the chest 4.8 cm inside the thighs when nothing stops it.
FOLD = {"L-Hip": [120.0, 0.0, 0.0], "R-Hip": [120.0, 0.0, 0.0], "L-Knee": [135.0], "R-Knee": [135.0],
        "Spine2": [50.0, 0.0, 0.0], "Spine3": [30.0, 0.0, 0.0]}  # fmt: skip


def _deepest_chest_in_thighs_while_folding(self_collision: bool) -> float:
    """Returns the deepest penetration (m) of the chest into either thigh while the tone
    folds a standing body, weightless in the air, into FOLD over 2 s."""
    built = build_model(load_skeleton(), PhysicsConfig(self_collision=self_collision), ToneConfig())
    model = built.model
    model.opt.gravity[:] = 0.0  # nothing but the drives and the bones' contacts acts
    data = mujoco.MjData(model)
    data.qpos[2] += 1.0
    target = model.qpos0.copy()
    for joint, angles in FOLD.items():
        target[built.hinge_qpos[joint]] = np.radians(angles)
    data.ctrl[:] = target[built.actuator_of_qpos]
    chest = np.flatnonzero(model.geom_bodyid == model.body("Spine3").id)
    thighs = [g for g in range(model.ngeom) if model.body(model.geom_bodyid[g]).name.endswith("UpperLeg")]
    deepest = 0.0
    for _ in range(int(2.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        for a in chest:
            for b in thighs:
                deepest = max(deepest, -mujoco.mj_geomDistance(model, data, a, b, 0.1, None))
    return deepest


def test_without_self_collision_the_folding_chest_passes_into_the_thighs():
    assert _deepest_chest_in_thighs_while_folding(False) > 0.03


def test_with_self_collision_the_folding_chest_stops_at_the_thighs_surface():
    assert _deepest_chest_in_thighs_while_folding(True) < 0.01


def test_the_bones_collide_only_with_self_collision_on_and_then_in_every_pair_not_excluded():
    skeleton = load_skeleton()
    off = build_model(skeleton, PhysicsConfig(), ToneConfig()).model
    on = build_model(skeleton, PhysicsConfig(self_collision=True), ToneConfig()).model
    assert off.npair == 0
    colliding, _ = self_collision_pairs(on, skeleton.trunk)
    assert sorted(zip(on.pair_geom1, on.pair_geom2, strict=True)) == colliding


def _rigid_group(model, body: int) -> int:
    while model.body_jntnum[body] == 0 and model.body_parentid[body] != 0:
        body = model.body_parentid[body]
    return body


def test_excluded_pairs_are_those_overlapping_when_standing_or_hanging_from_one_rigid_group():
    """A pair is left out of self-collision because the box-and-capsule body cannot keep it
    apart: it interpenetrates in the standing pose, or both bones are joined to the same
    rigid group (their joints sit on one box). Bones joined by a joint are no pair at all,
    nor are two bones of the trunk (the belly between them folds)."""
    for name in ("adult-male", "adult-female", "adult-male-neck"):
        skeleton = load_skeleton(name)
        model = build_model(skeleton, PhysicsConfig(), ToneConfig()).model
        colliding, excluded = self_collision_pairs(model, skeleton.trunk)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        group = {b: _rigid_group(model, b) for b in range(1, model.nbody)}
        parent_group = {b: group.get(model.body_parentid[group[b]], 0) for b in group}
        for a, b in colliding + excluded:
            ga, gb = group[model.geom_bodyid[a]], group[model.geom_bodyid[b]]
            assert ga != gb and parent_group[ga] != gb and parent_group[gb] != ga  # not joined
            assert not {model.body(ga).name, model.body(gb).name} <= set(skeleton.trunk)
            standing = mujoco.mj_geomDistance(model, data, a, b, 0.05, None)
            siblings = parent_group[ga] == parent_group[gb]
            assert ((a, b) in excluded) == (standing < 0 or siblings)
        names = {frozenset(model.body(model.geom_bodyid[g]).name for g in pair) for pair in excluded}
        assert frozenset({"Spine3", "L-UpperLeg"}) not in names  # the chest on the thighs collides
        assert frozenset({"L-Hand", "L-UpperLeg"}) in names  # the hanging hand touches the thigh
        n_geoms = int((model.geom_bodyid != 0).sum())
        assert len(colliding) > n_geoms * (n_geoms - 1) / 2 * 0.6  # most pairs collide
