import pytest

from skelevo.errors import ConfigError
from skelevo.skeleton import load_skeleton, skeleton_text

TABLE_I_BONES = [
    "Spine1",
    "Spine2",
    "Spine3",
    "L-Clavicle",
    "L-UpperArm",
    "L-LowerArm",
    "L-Hand",
    "L-Hip",
    "L-UpperLeg",
    "L-LowerLeg",
    "L-Foot",
    "R-Clavicle",
    "R-UpperArm",
    "R-LowerArm",
    "R-Hand",
    "R-Hip",
    "R-UpperLeg",
    "R-LowerLeg",
    "R-Foot",
    "Head",
]
TABLE_I_JOINTS = [
    "Spine1",
    "Spine2",
    "Spine3",
    "Neck",
    "L-Shoulder",
    "L-Elbow",
    "L-Wrist",
    "L-Hip",
    "L-Knee",
    "L-Ankle",
    "R-Shoulder",
    "R-Elbow",
    "R-Wrist",
    "R-Hip",
    "R-Knee",
    "R-Ankle",
]


def test_the_default_skeleton_has_table_one_bones_numbered_and_named_in_order():
    skeleton = load_skeleton()
    assert [(b.index, b.name) for b in skeleton.bones] == list(enumerate(TABLE_I_BONES, 1))


def test_the_default_skeleton_has_table_one_sixteen_joints():
    assert sorted(j.name for j in load_skeleton().joints) == sorted(TABLE_I_JOINTS)


def test_spine1_is_the_root_with_the_free_joint_and_clavicles_and_hips_are_rigid():
    skeleton = load_skeleton()
    assert skeleton.bone(1).parent is None and skeleton.bone(1).joint.type == "free"
    for name in ("L-Clavicle", "R-Clavicle", "L-Hip", "R-Hip"):
        assert skeleton.bone(name).joint is None
    assert skeleton.bone("L-Clavicle").parent == "Spine3"
    assert skeleton.bone("R-Hip").parent == "Spine1"


def test_five_sequences_leave_the_root_down_to_feet_hands_and_head():
    skeleton = load_skeleton()
    leaves = {b.name for b in skeleton.bones if not skeleton.children(b.name)}
    assert leaves == {"L-Foot", "R-Foot", "L-Hand", "R-Hand", "Head"}


def test_forward_sequence_is_every_descendant_and_backward_sequence_the_path_to_the_root():
    skeleton = load_skeleton()
    assert [b.name for b in skeleton.forward_sequence("L-UpperArm")] == ["L-LowerArm", "L-Hand"]
    assert [b.name for b in skeleton.backward_sequence("L-Hand")] == [
        "L-LowerArm",
        "L-UpperArm",
        "L-Clavicle",
        "Spine3",
        "Spine2",
        "Spine1",
    ]
    assert len(skeleton.forward_sequence("Spine1")) == 19
    assert skeleton.backward_sequence("Spine1") == ()
    assert skeleton.forward_sequence("Head") == ()


def test_the_body_weighs_seventy_three_kilograms_in_de_leva_proportions():
    skeleton = load_skeleton()
    assert abs(sum(b.mass for b in skeleton.bones) - 73.0) < 1e-9
    thighs = skeleton.bone("L-UpperLeg").mass + skeleton.bone("R-UpperLeg").mass
    assert abs(thighs / 73.0 - 2 * 0.1416) < 1e-3  # de Leva: thigh 14.16 % each


BROKEN_SKELETONS = {
    "unknown geom type": ('type = "sphere", pos = [0.01', 'type = "cylinder", pos = [0.01', "not one of"),
    "negative mass": ("mass = 6.14", "mass = -6.14", "must be > 0"),
    "foot without a box": ('feet = ["L-Foot", "R-Foot"]', 'feet = ["Head", "R-Foot"]', "needs a box geom"),
    "mass that does not add up": ("mass = 73.0", "mass = 80.0", "the bones weigh 73"),
    "negative stiffness": ("strength = [119, 41], kp = 600", "strength = [119, 41], kp = -600", "kp > 0"),
    "unknown parent": ('parent = "Spine2"', 'parent = "Spine9"', "must be listed before it"),
}


@pytest.mark.parametrize("name", sorted(BROKEN_SKELETONS))
def test_a_broken_skeleton_file_is_one_clear_config_error(name, tmp_path):
    old, new, expected = BROKEN_SKELETONS[name]
    text = skeleton_text()
    assert old in text
    path = tmp_path / "broken.skeleton.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=expected):
        load_skeleton(str(path))
