"""§IV's pre-processing: from lying on the floor to seated, once, identically for all.

With ``poses.reach = "script"`` the scripted motion interpolates the joint angles (and
the root's pitch) from the lying to the seated pose over ``poses.script_time``, resting
on the floor: it is kinematic and not part of what evolution learns, as in the paper
("pre-processed and then stored"). With ``"placed"`` the start pose is put down directly
(a seat would be in the script's way; a lying start needs none). The seated pose then
settles under gravity, contacts and the tone holding it for ``poses.settle_time``; that
physical state is where every evaluation starts. It is a deterministic function of the
config, so it is regenerated rather than shipped, and the run directory stores it
(``seated_state.npy``) for replay.

A task with ``[start]`` names its start by posture and contacts instead: the start pose is
found for the body given (``skelevo.start_pose.find_start_pose``) and put down directly
(no script); its settled state is the same settling of that pose, to the bit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from skelevo.config import Config, PoseConfig, StartConfig, line_of
from skelevo.errors import ConfigError
from skelevo.model import BuiltModel, PosePlacer, pose_qpos
from skelevo.tasks import load_task

if TYPE_CHECKING:  # found_start imports it when first called
    from skelevo.start_pose import FoundPose


@dataclass(frozen=True)
class InitialPose:
    """The stored start of every evaluation.

    settling: (frames x nq) qpos of the start pose settling, at the physics timestep.
    seated_state: (nstate,) mjSTATE_FULLPHYSICS at time 0. seated_ctrl, standing_ctrl,
    via_ctrl: (nu,) tone targets of the three poses, rad. The kinematic lying-to-seated
    motion that comes before the settling is only needed to show the whole motion: see
    ``lying_to_seated``. found: the start found for a task's ``[start]``
    (``start_pose.FoundPose.record()``: its angles, contact heights, tries), else None.
    key_pose: poses.standing as angles (found for the body when it names a posture:
    ``key_pose``); found_key_pose: what was found then, else None.
    """

    settling: np.ndarray
    seated_state: np.ndarray
    seated_ctrl: np.ndarray
    standing_ctrl: np.ndarray
    via_ctrl: np.ndarray
    found: dict | None = None
    key_pose: PoseConfig = PoseConfig()
    found_key_pose: dict | None = None


def key_pose(built: BuiltModel, config: Config) -> tuple[PoseConfig, dict | None]:
    """Returns ``poses.standing`` (a stage's key pose) as angles, found for this body when
    it names a posture (``start_pose.found_key_pose``), and what was found (else None)."""
    if config.poses.standing.posture is None:
        return config.poses.standing, None
    from skelevo.start_pose import found_key_pose  # it settles poses the way this module does

    return found_key_pose(built, config, config.poses.standing)


def checked_pose(built: BuiltModel, pose: PoseConfig, key: str) -> np.ndarray:
    """Returns the qpos (nq,) of a config pose on the floor, or raises ConfigError naming
    ``key`` (e.g. "poses.seated") for an unknown joint, a wrong number of angles or one out
    of range."""
    skeleton = built.skeleton
    for name, angles in pose.joints.items():
        joint = next((j for j in skeleton.joints if j.name == name and j.type == "hinge"), None)
        if joint is None:
            known = ", ".join(j.name for j in skeleton.joints if j.type == "hinge")
            raise ConfigError(f"{key}.joints: unknown joint {name!r}; joints are {known}")
        if len(angles) != len(joint.dofs):
            raise ConfigError(
                f"{key}.joints.{name}: expected one angle per dof ({len(joint.dofs)}), found {len(angles)}"
            )
        for k, (angle, dof) in enumerate(zip(angles, joint.dofs, strict=True)):
            lo, hi = dof.range_deg
            if not lo <= angle <= hi:
                raise ConfigError(
                    f"{key}.joints.{name}[{k}]: {angle:g} deg is outside the joint range [{lo:g}, {hi:g}]"
                )
    return pose_qpos(built, pose.joints, pose.root_pitch)


def make_initial_pose(built: BuiltModel, config: Config) -> InitialPose:
    """Returns the settled seated state every evaluation starts from, and the tone targets."""
    model = built.model
    poses, found = config.poses, None
    # A [start] is found for this body, then settled as a placed poses.seated (with
    # keep_given, only where the given poses.seated does not rest on this body: below).
    if config.start is not None and not config.start.keep_given:
        pose = found_start(built, config)
        poses, found = poses.model_copy(update={"seated": pose.pose, "reach": "placed"}), pose.record()
    checked_pose(built, poses.lying, "poses.lying")  # validated; the script interpolates its angles
    seated = checked_pose(built, poses.seated, "poses.seated")
    standing_pose, found_key = key_pose(built, config)
    standing = checked_pose(built, standing_pose, "poses.standing")
    via = checked_pose(built, poses.via, "poses.via")
    seated_ctrl = seated[built.actuator_of_qpos]
    standing_ctrl = standing[built.actuator_of_qpos]

    h = model.opt.timestep
    settling = []
    data = mujoco.MjData(model)
    data.qpos[:] = seated
    data.ctrl[:] = seated_ctrl
    mujoco.mj_forward(model, data)
    for _ in range(int(round(poses.settle_time / h))):
        mujoco.mj_step(model, data)
        settling.append(data.qpos.copy())
    if not np.isfinite(data.qpos).all():
        raise ConfigError("poses.seated: the seated pose diverged while settling")
    data.time = 0.0
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    if config.start is not None and config.start.keep_given:
        from skelevo.start_pose import given_start_rests

        start = config.start
        why = given_start_rests(built, config, start.posture, start.contacts, state, seated_ctrl, settling[0])
        if why is not None:  # not this body's: found for it instead
            found_config = config.model_copy(update={"start": start.model_copy(update={"keep_given": False})})
            initial = make_initial_pose(built, found_config)
            return dataclasses.replace(initial, found={**initial.found, "given_pose_rejected": why})
    return InitialPose(
        settling=np.array(settling),
        seated_state=state,
        seated_ctrl=seated_ctrl,
        standing_ctrl=standing_ctrl,
        via_ctrl=via[built.actuator_of_qpos],
        found=found,
        key_pose=standing_pose,
        found_key_pose=found_key,
    )


def found_start(built: BuiltModel, config: Config) -> FoundPose:
    """Returns the config's ``[start]`` found for this body (``start_pose.FoundPose``), or
    raises ConfigError naming the task file, key and line."""
    from skelevo.start_pose import find_start_pose  # it settles poses the way this module does

    start = config.start
    try:
        return find_start_pose(built, config, start.pose or start.posture, start.contacts, seat=start.seat)
    except ConfigError as exc:
        raise _in_task_file(config, exc) from None


def _in_task_file(config: Config, error: ConfigError) -> ConfigError:
    """Returns a start error ("start.contacts: ...") naming the task file and the line of
    its key, when the task file sets ``[start]`` (not a config file)."""
    document, source, text = load_task(config.task)
    key, rest = error.message.split(": ", 1)
    if not key.startswith("start") or "start" not in document:
        return error
    if StartConfig.model_validate(document["start"]) != config.start:
        return error  # a config file's [start], not the task's
    loc = tuple(key.split(".")[:2])  # start.pose.joints.X: the line of start.pose
    return ConfigError(f"{source}: {key}{line_of(text, loc)}: {rest}", located=True)


def lying_to_seated(built: BuiltModel, config: Config) -> np.ndarray:
    """Returns the scripted, kinematic lying-to-seated motion: (frames x nq) qpos at the
    physics timestep over ``poses.script_time``, resting on the floor. (About 0.8 s of
    Python for the default: computed only when a motion is shown, not for evaluation.)"""
    poses, h = config.poses, built.model.opt.timestep
    if poses.reach != "script":  # the start pose is placed: no motion before the settling
        return np.empty((0, built.model.nq))
    frames = max(2, int(round(poses.script_time / h)))
    place = PosePlacer(built)
    script = []
    for s in np.linspace(0.0, 1.0, frames):
        s = 0.5 - 0.5 * math.cos(math.pi * s)  # ease in and out
        joints = {
            name: [
                (1 - s) * a + s * b
                for a, b in zip(_angles(poses.lying, name, n), _angles(poses.seated, name, n), strict=True)
            ]
            for name, n in ((j.name, len(j.dofs)) for j in built.skeleton.joints if j.type == "hinge")
        }
        pitch = (1 - s) * poses.lying.root_pitch + s * poses.seated.root_pitch
        script.append(place(joints, pitch))
    return np.array(script)


def _angles(pose: PoseConfig, name: str, n: int) -> list[float]:
    return list(pose.joints.get(name, [0.0] * n))
