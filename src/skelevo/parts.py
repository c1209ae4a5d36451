"""Named body parts, resolved from the skeleton's roles and tree, never from bone names.

A stage goal (``[stages.goal]`` of a task) names parts: a region for some, floor contact
for others. The skeleton file names the feet, hips, head and hands; the rest follows from
the tree: the knees are the joints of the feet's parents (the shanks), the elbows those of
the hands' parents (the forearms), the trunk (synonym ``back``) the path from the root up
to the lowest common ancestor of the head and the hands (Spine1-3 in Table I), the
buttocks the hip bones.

Each part gives, for a pose, (1) its points, which must all lie in the part's region,
and (2) the floor gap of each of its bones (the lowest point of the bone's geometry, m),
which must be within the ground tolerance for a contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from skelevo.config import PARTS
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
    "head" (the head centroid), "joints" (each bone's frame origin, its proximal joint),
    "com" (each bone's centre of mass).
    """

    name: str
    bones: tuple[str, ...]
    points: str
    corners: tuple[int, ...] = (0, 1, 2, 3)


def trunk_bones(skeleton: Skeleton) -> tuple[str, ...]:
    """Returns the root-to-shoulder-girdle path: the lowest common ancestor of the head and
    the hands and every bone between it and the root."""
    paths = [
        [skeleton.bone(n).name, *(b.name for b in skeleton.backward_sequence(n))]
        for n in (skeleton.head, *skeleton.hands)
    ]
    common = set(paths[0]).intersection(*paths[1:])
    top = next(n for n in paths[0] if n in common)  # the lowest one: paths run upwards from the part
    return (top, *(b.name for b in skeleton.backward_sequence(top)))[::-1]


def resolve_parts(skeleton: Skeleton) -> dict[str, Part]:
    """Returns every part of PARTS for this skeleton."""
    parents = {b.name: b.parent for b in skeleton.bones}
    trunk = trunk_bones(skeleton)
    parts = {
        "feet": Part("feet", skeleton.feet, "soles"),
        "heels": Part("heels", skeleton.feet, "soles", _HEEL_CORNERS),
        "toes": Part("toes", skeleton.feet, "soles", _TOE_CORNERS),
        "hips": Part("hips", skeleton.hips, "hips"),
        "buttocks": Part("buttocks", skeleton.hips, "com"),
        "head": Part("head", (skeleton.head,), "head"),
        "hands": Part("hands", skeleton.hands, "com"),
        "knees": Part("knees", tuple(parents[f] for f in skeleton.feet), "joints"),
        "elbows": Part("elbows", tuple(parents[h] for h in skeleton.hands), "joints"),
        "trunk": Part("trunk", trunk, "com"),
        "back": Part("back", trunk, "com"),
    }
    return {name: parts[name] for name in PARTS}  # every name a task may use, no other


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
        ids = [model.body(b).id for b in part.bones]
        return (data.xpos if part.points == "joints" else data.xipos)[ids].copy()

    def floor_gaps(self, name: str) -> np.ndarray:
        """Returns how high each bone of a part is above the floor, (bones,) m (negative:
        pressed into it). A foot part's bone: its highest sole corner of the part (a foot
        is down when flat); any other bone: the lowest point of its geometry."""
        model, data = self.built.model, self._data
        if self.parts[name].points == "soles":
            return self.points(name)[:, 2].reshape(len(self.parts[name].bones), -1).max(axis=1)
        return np.array(
            [min(lowest_point(model, data, g) for g in self._geoms[bone]) for bone in self.parts[name].bones]
        )
