"""Named body parts, resolved from the skeleton's roles and tree, never from bone names.

A stage goal (``[stages.goal]`` of a task) names parts: a region for some, floor contact
for others. The skeleton file names the feet, hips, head and hands; the rest follows from
the tree: the knees are the distal ends of the thighs (the kneecaps: the bones two up from
the feet), the elbows those of the upper arms (two up from the hands), the trunk (synonym
``back``) the chest: the lowest common ancestor of the head and the hands (Spine3 in
Table I: the shoulder blades lying on the back, the chest lying face down), the buttocks
the hip bones. A start (``skelevo.start_pose``) and a stage goal read these same parts.

Why these and not every spine bone or the shank's lowest point: with every Spine bone
required down no body lies supine (the pelvis is rigid and the buttocks' spheres stick
out 2.5 cm behind its box, as a lying person's lumbar curve is off the floor), and lying
prone the shank stays 2.2-2.5 cm up, the thigh being thicker (docs/method.md, "Start
poses found").

Each part gives, for a pose, (1) its points, which must all lie in the part's region,
and (2) the floor gap of each of its bones (the lowest point of the bone's geometry, m),
which must be within the ground tolerance for a contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from skelevo.config import PARTS
from skelevo.errors import ConfigError
from skelevo.model import BuiltModel, lowest_point
from skelevo.skeleton import Skeleton

# Sole corner k of each foot is (sx, sy) = [(1, 1), (1, -1), (-1, 1), (-1, -1)][k] (model.py):
# corners 0-1 are at the toe end, 2-3 at the heel end.
_TOE_CORNERS, _HEEL_CORNERS = (0, 1), (2, 3)


@dataclass(frozen=True)
class Part:
    """A named part: its bones and how its points are read.

    bones: bone names. points: "soles" (sole corners of the feet; ``corners`` selects
    which of each foot's four), "hips" (centroid of the hip joint centres, one point),
    "head" (the head centroid), "ends" (the centre of the distal end of each bone's
    capsule: the kneecap of a thigh, the point of the elbow of an upper arm), "com" (each
    bone's centre of mass).
    """

    name: str
    bones: tuple[str, ...]
    points: str
    corners: tuple[int, ...] = (0, 1, 2, 3)


def resolve_parts(skeleton: Skeleton) -> dict[str, Part]:
    """Returns every part of PARTS for this skeleton."""
    parents = {b.name: b.parent for b in skeleton.bones}
    chest = skeleton.trunk[-1]
    parts = {
        "feet": Part("feet", skeleton.feet, "soles"),
        "heels": Part("heels", skeleton.feet, "soles", _HEEL_CORNERS),
        "toes": Part("toes", skeleton.feet, "soles", _TOE_CORNERS),
        "hips": Part("hips", skeleton.hips, "hips"),
        "buttocks": Part("buttocks", skeleton.hips, "com"),
        "head": Part("head", (skeleton.head,), "head"),
        "hands": Part("hands", skeleton.hands, "com"),
        "knees": Part("knees", tuple(parents[parents[f]] for f in skeleton.feet), "ends"),
        "elbows": Part("elbows", tuple(parents[parents[h]] for h in skeleton.hands), "ends"),
        "trunk": Part("trunk", (chest,), "com"),
        "back": Part("back", (chest,), "com"),
    }
    return {name: parts[name] for name in PARTS}  # every name a task may use, no other


def end_capsule(model: mujoco.MjModel, part: str, bone: str) -> int:
    """Returns the geom id of a bone's capsule (the first), whose distal end is the point
    of a part read as "ends", or raises ConfigError naming the part."""
    body = model.body(bone).id
    capsules = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
    ]
    if not capsules:
        raise ConfigError(f"{part}: bone {bone!r} has no capsule to find its distal end")
    return capsules[0]


def capsule_end(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """Returns the centre (3,) m of the end of capsule g farther from its bone's origin
    (the joint it hangs from): the bone's distal end. Its radius below it is the lowest
    point there."""
    axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
    origin = data.xpos[model.geom_bodyid[g]]
    ends = (data.geom_xpos[g] + axis, data.geom_xpos[g] - axis)
    return max(ends, key=lambda p: float(np.linalg.norm(p - origin))).copy()


class PartReader:
    """Reads the parts' points and floor gaps from poses of one built model."""

    def __init__(self, built: BuiltModel):
        self.built = built
        self.parts = resolve_parts(built.skeleton)
        self._data = mujoco.MjData(built.model)
        model = built.model
        self._geoms = {
            b.name: [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(b.name).id]
            for b in built.skeleton.bones
        }

    def pose(self, qpos: np.ndarray) -> None:
        """Places the body at qpos (nq,) for the reads that follow."""
        self._data.qpos[:] = qpos
        mujoco.mj_kinematics(self.built.model, self._data)

    def points(self, name: str) -> np.ndarray:
        """Returns the points of a part in the current pose, (k x 3) m."""
        part, model, data = self.parts[name], self.built.model, self._data
        if part.points == "soles":
            return np.array([data.site(f"{foot}:sole{k}").xpos for foot in part.bones for k in part.corners])
        if part.points == "hips":
            return np.mean([data.site(f"{hip}:centre").xpos for hip in part.bones], axis=0, keepdims=True)
        if part.points == "head":
            return data.site(f"{part.bones[0]}:centroid").xpos[None].copy()
        if part.points == "ends":
            return np.array([capsule_end(model, data, end_capsule(model, name, b)) for b in part.bones])
        return data.xipos[[model.body(b).id for b in part.bones]].copy()

    def floor_gaps(self, name: str) -> np.ndarray:
        """Returns how high each bone of a part is above the floor, (bones,) m (negative:
        pressed into it). A foot part's bone: its highest sole corner of the part (a foot
        is down when flat); a knee or elbow: the bottom of its capsule's distal end; any
        other bone: the lowest point of its geometry."""
        model, data = self.built.model, self._data
        if self.parts[name].points == "soles":
            return self.points(name)[:, 2].reshape(len(self.parts[name].bones), -1).max(axis=1)
        if self.parts[name].points == "ends":
            radii = [model.geom_size[end_capsule(model, name, b), 0] for b in self.parts[name].bones]
            return self.points(name)[:, 2] - np.array(radii)
        return np.array(
            [min(lowest_point(model, data, g) for g in self._geoms[bone]) for bone in self.parts[name].bones]
        )
