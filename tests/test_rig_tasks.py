"""The shipped tasks on bodies imported from third-party rigs (``make assets``): what the
physics must do for each fix that made a task run on a rig (issue 12, item 2)."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import require_tool

from skelevo.experiment import load_config
from skelevo.model import build_model
from skelevo.rigs import import_rig
from skelevo.skeleton import load_skeleton
from skelevo.start_pose import BodyParts, find_start_pose, free_angles

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "tests" / "assets"
CMU = ASSETS / "bvh" / "01_01.bvh"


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
    start = find_start_pose(built, config, config.start.posture, config.start.contacts)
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
    # Face down: the chest's forward axis points at the floor.
    assert data.xmat[model.body("Spine3").id].reshape(3, 3)[2, 0] < -0.95
