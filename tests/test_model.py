import mujoco
import numpy as np

from skelevo.config import PhysicsConfig, ToneConfig
from skelevo.model import build_model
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
