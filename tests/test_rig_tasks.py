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


def test_the_cmu_rig_with_unequal_legs_lies_supine_with_back_buttocks_and_both_heels_down(cmu):
    config = load_config(task="supine", skeleton=cmu)
    built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
    assert len(free_angles(BodyParts(built))) == 11  # its legs are not mirror images: each searched

    start = find_start_pose(built, config, config.start.posture, config.start.contacts)

    # Every part down after settling (the search used to stall with the back 13 mm up).
    assert set(start.contacts_reached) == {"back", "buttocks", "heels"}
    assert max(start.contacts_reached.values()) <= 0.002
    model, data = built.model, mujoco.MjData(built.model)
    mujoco.mj_setState(model, data, start.settled_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    floor = model.geom("floor").id
    touching = {
        model.body(model.geom_bodyid[c.geom2 if c.geom1 == floor else c.geom1]).name
        for c in data.contact[: data.ncon]
        if floor in (c.geom1, c.geom2)
    }
    assert {"Spine3", "L-Foot", "R-Foot"} <= touching
    assert touching & {"L-Hip", "R-Hip"}
    # Lying on the back: the chest's forward axis points up.
    assert data.xmat[model.body("Spine3").id].reshape(3, 3)[2, 0] > 0.95
