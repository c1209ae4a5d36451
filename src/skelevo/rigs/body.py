"""A physics body from a rig's own joints, and where each rig joint rides on it.

The rig is first turned into skelevo's standing frame (x forward, y to the body's left,
z up, metres, floor at z = 0, mid-hip above the origin) and into its *canonical pose*:
its rest pose with each arm and leg segment turned, by the smallest rotation, to hang
straight down (a T- or A-pose's arms come down to the sides, splayed legs close), each
foot kept as it rests and each hand turned to hang along its forearm. skelevo's
standing reference pose is that pose: every bone of the physics body starts at a rig
joint (the hips, two spine joints, the neck, the shoulders, elbows, wrists, hips, knees
and ankles), so a rig joint that rides on a bone, rigidly, is exactly where the
simulated bone puts it, whatever the rig's units, up axis and rest pose.

Which spine joints bend: of the joints on the path from the hips up to the chest (where
the arms branch), the two nearest de Leva's navel and xiphoid heights, as a fraction of
the hips-to-neck height; the neck is the first joint above the chest, 2 % of stature
or more above it. Segment masses, centres of mass and radii of gyration are de Leva's
shares of the given mass and of these lengths (``skelevo.anthropometry``); the trunk's
masses sit in front of the rig's spine joints, where the body balances over its ankles
(``_balance``; docs/method.md, "Your character").
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skelevo.anthropometry import DE_LEVA, Layout, Sex, SideLayout, generate
from skelevo.errors import ConfigError
from skelevo.rigs.mapping import SIDES, bone_map
from skelevo.rigs.reading import Rig

DEFAULT_STATURE = 1.75  # m: a rig whose units say nothing is scaled to this stature
BODY_MASS_INDEX = 22.0  # kg/m²: the stated default mass, mass = 22 x stature²
UNITS = ((0.5, 2.6, 1.0, "m"), (50.0, 260.0, 0.01, "cm"), (500.0, 2600.0, 0.001, "mm"))

ALIGNED = {  # segment: the segment whose joint it points to when it hangs straight down
    "UpperArm": "LowerArm",
    "LowerArm": "Hand",
    "UpperLeg": "LowerLeg",
    "LowerLeg": "Foot",
}


@dataclass(frozen=True)
class RigBody:
    """A rig on skelevo's body.

    mapping: {skelevo bone: rig joint} as mapped (``skelevo.rigs.mapping.bone_map``: the
    limbs, Spine1 the hips, Spine3 the chest, Head the rig's head). origins: {skelevo
    bone: the rig joint at its origin} for every bone that has one (Head: the neck).
    carriers: (n,) for each rig joint the skelevo bone it rides on (None: a joint above
    the hips, which stays as it rests). to_standing: (4, 4) rig space to skelevo's
    standing frame (a rotation, a scale and a shift). canonical: (n, 4, 4) each rig
    joint's transform in the standing frame, canonical pose. stature: m; scale: m per
    rig unit; units: how the scale was chosen ("m", "cm", "mm", "stature given",
    "unknown units").
    """

    rig: Rig
    mapping: dict[str, int]
    origins: dict[str, int]
    carriers: tuple[str | None, ...]
    to_standing: np.ndarray
    canonical: np.ndarray
    layout: Layout
    stature: float
    scale: float
    units: str


def _snap(v: np.ndarray) -> np.ndarray:
    """Returns the signed unit axis nearest v."""
    k = int(np.argmax(np.abs(v)))
    out = np.zeros(3)
    out[k] = np.sign(v[k])
    return out


def _turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Returns the smallest rotation (3, 3) taking direction a to direction b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis, cos = np.cross(a, b), float(np.dot(a, b))
    sin = np.linalg.norm(axis)
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])  # half a turn
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / sin
    return np.eye(3) + sin * k + (1 - cos) * k @ k


def _order(rig: Rig) -> list[int]:
    """Returns the joints, every parent before its children."""
    return sorted(range(len(rig.names)), key=lambda j: (rig.depth(j), j))


def _axes(rig: Rig, mapping: dict[str, int]) -> np.ndarray:
    """Returns the rotation (4, 4) from rig space to forward / left / up axes."""
    position = rig.rest[:, :3, 3]
    feet = (position[mapping["L-Foot"]] + position[mapping["R-Foot"]]) / 2
    up = _snap(position[mapping["Head"]] - feet)
    across = position[mapping["L-UpperLeg"]] - position[mapping["R-UpperLeg"]]
    left = _snap(across - np.dot(across, up) * up)
    rotation = np.eye(4)
    rotation[:3, :3] = np.stack([np.cross(left, up), left, up])
    return rotation


def _canonical(rig: Rig, mapping: dict[str, int], axes: np.ndarray) -> np.ndarray:
    """Returns each joint's transform in the canonical pose, (n, 4, 4), in the rotated rig space."""
    turned = axes @ rig.rest
    segment_of = {j: bone.split("-", 1)[1] for bone, j in mapping.items() if "-" in bone}
    side_of = {j: bone.split("-", 1)[0] for bone, j in mapping.items() if "-" in bone}
    out = np.empty_like(turned)
    for j in _order(rig):
        parent = int(rig.parents[j])
        out[j] = turned[j] if parent < 0 else out[parent] @ np.linalg.solve(turned[parent], turned[j])
        segment = segment_of.get(j)
        if segment in ALIGNED:
            child = mapping[f"{side_of[j]}-{ALIGNED[segment]}"]
            target = out[j] @ np.linalg.solve(turned[j], turned[child])
            _hang(out[j], target[:3, 3] - out[j][:3, 3])
        elif segment == "Hand":
            below = [k for k in range(len(rig.names)) if rig.is_below(k, j)]
            if below:
                tips = np.array([out[j] @ np.linalg.solve(turned[j], turned[k]) for k in below])[:, :3, 3]
                direction = tips.mean(axis=0) - out[j][:3, 3]
                if np.linalg.norm(direction) > 1e-6 * np.linalg.norm(out[j][:3, :3]):
                    _hang(out[j], direction)
        elif segment == "Foot":
            out[j][:3, :3] = turned[j][:3, :3]  # the sole as it rests
    return out


def _hang(transform: np.ndarray, direction: np.ndarray) -> None:
    """Turns a joint's transform (in place, about its origin) so ``direction`` points down."""
    transform[:3, :3] = _turn(direction, np.array([0.0, 0.0, -1.0])) @ transform[:3, :3]


def _posed_points(rig: Rig, axes: np.ndarray, canonical: np.ndarray) -> np.ndarray:
    """Returns the rig's points in the canonical pose, (m, 3)."""
    skinning = canonical @ np.linalg.inv(axes @ rig.rest)  # (n, 4, 4): rest to canonical, per joint
    homogeneous = np.c_[rig.points @ axes[:3, :3].T, np.ones(len(rig.points))]
    return np.einsum("pk,pkij,pj->pi", rig.point_weights, skinning[rig.point_joints], homogeneous)[:, :3]


def _scale(height: float, stature: float | None) -> tuple[float, str]:
    if stature is not None:
        return stature / height, "stature given"
    for low, high, scale, unit in UNITS:
        if low <= height <= high:
            return scale, unit
    return DEFAULT_STATURE / height, "unknown units"


def _trunk(rig: Rig, mapping: dict[str, int], heights: np.ndarray, stature: float, sex: Sex) -> dict[str, int]:
    """Returns the rig joints at the origins of Spine2, Spine3 and the Head (see the module)."""
    path = [mapping["Head"]]
    while path[-1] != mapping["Spine1"]:
        path.append(int(rig.parents[path[-1]]))
    path.reverse()  # hips ... chest ... head
    chest = path.index(mapping["Spine3"])
    near = 0.02 * stature
    neck = next((j for j in path[chest + 1 :] if heights[j] - heights[path[chest]] >= near), None)
    spine = [j for j in path[1 : chest + 1] if heights[j] >= near]
    if neck is None or len(spine) < 2:
        raise ConfigError(
            f"{rig.source}: skelevo needs two spine joints between the hips and the chest and a neck "
            f"above the chest; this rig has {len(spine)} and {'a' if neck is not None else 'no'} neck"
        )
    seg = DE_LEVA[sex]
    to_c7 = 1 - seg["head"].length - 0.039 - seg["shank"].length - seg["thigh"].length
    navel = seg["lower_trunk"].length / to_c7 * heights[neck]
    xiphoid = (seg["lower_trunk"].length + seg["mid_trunk"].length) / to_c7 * heights[neck]
    pairs = [(a, b) for k, a in enumerate(spine) for b in spine[k + 1 :]]
    lower, upper = min(pairs, key=lambda p: abs(heights[p[0]] - navel) + abs(heights[p[1]] - xiphoid))
    return {"Spine2": lower, "Spine3": upper, "Head": neck}


def rig_body(
    rig: Rig,
    given: dict[str, int] | None = None,
    *,
    sex: Sex = "male",
    stature: float | None = None,
    scale: float | None = None,
) -> RigBody:
    """Returns the rig on skelevo's body. given: a mapping file's {skelevo bone: rig
    joint}; stature (m) overrides the units the rig's height suggests; scale (m per rig
    unit) fixes them (an import's, when exporting onto the rig again)."""
    mapping = bone_map(rig, given)
    axes = _axes(rig, mapping)
    canonical = _canonical(rig, mapping, axes)
    points = _posed_points(rig, axes, canonical)
    floor, top = points[:, 2].min(), points[:, 2].max()
    if scale is not None:
        units = "as imported"
    else:
        scale, units = _scale(top - floor, stature)
    height = (top - floor) * scale
    position = canonical[:, :3, 3]
    midhip = (position[mapping["L-UpperLeg"]] + position[mapping["R-UpperLeg"]]) / 2
    standing = np.diag([scale, scale, scale, 1.0])
    standing[:3, 3] = -scale * np.array([midhip[0], midhip[1], floor])
    canonical = standing @ canonical
    to_standing = standing @ axes
    position = canonical[:, :3, 3]
    heights = position[:, 2] - scale * (midhip[2] - floor)  # above the mid-hip point
    origins = {**mapping, **_trunk(rig, mapping, heights, height, sex)}
    layout = _layout(origins, position, height)
    return RigBody(
        rig,
        mapping,
        origins,
        _carriers(rig, origins),
        to_standing,
        canonical,
        layout,
        float(height),
        float(scale),
        units,
    )


def _layout(origins: dict[str, int], position: np.ndarray, stature: float) -> Layout:
    def at(bone: str) -> np.ndarray:
        return position[origins[bone]]

    midhip = (at("L-UpperLeg") + at("R-UpperLeg")) / 2
    sides = {}
    for side in SIDES:
        shoulder = at(f"{side}-UpperArm")
        if f"{side}-Clavicle" in origins:
            clavicle = at(f"{side}-Clavicle") - at("Spine3")
        else:  # the de Leva body's: beside the sternum, 0.022 x stature above the shoulder
            across = shoulder - at("Spine3")
            clavicle = np.array([across[0], 0.1 * across[1], across[2] + 0.022 * stature])
        sides[side] = SideLayout(
            hip=_vec(at(f"{side}-UpperLeg") - midhip),
            thigh=_dist(at(f"{side}-LowerLeg"), at(f"{side}-UpperLeg")),
            shank=_dist(at(f"{side}-Foot"), at(f"{side}-LowerLeg")),
            ankle_height=float(at(f"{side}-Foot")[2]),
            clavicle=_vec(clavicle),
            shoulder=_vec(shoulder - at("Spine3") - clavicle),
            upper_arm=_dist(at(f"{side}-LowerArm"), shoulder),
            lower_arm=_dist(at(f"{side}-Hand"), at(f"{side}-LowerArm")),
        )
    return Layout(
        hip_height=float(midhip[2]),
        spine2=_vec(at("Spine2") - midhip),
        spine3=_vec(at("Spine3") - at("Spine2")),
        neck=_vec(at("Head") - at("Spine3")),
        head=float(stature - at("Head")[2]),
        sides=sides,
    )


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _dist(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b))


def _carriers(rig: Rig, origins: dict[str, int]) -> tuple[str | None, ...]:
    """Returns, for each rig joint, the skelevo bone whose origin is it or its nearest such ancestor."""
    bone_at = {j: bone for bone, j in origins.items()}
    out = []
    for j in range(len(rig.names)):
        k = j
        while k >= 0 and k not in bone_at:
            k = int(rig.parents[k])
        out.append(bone_at.get(k))
    return tuple(out)


def skeleton_document(body: RigBody, *, mass: float | None, sex: Sex, name: str) -> dict:
    """Returns the skeleton document of the rig's body, with a ``rig`` table recording
    the import (the file's name and SHA-256, the scale, every bone's rig joint)."""
    if mass is None:
        mass = round(BODY_MASS_INDEX * body.stature**2, 1)
    document = generate(body.stature, mass, sex, name=name, layout=body.layout)
    _balance(document)
    document["rig"] = {
        "file": Path(body.rig.source).name,
        "sha256": hashlib.sha256(Path(body.rig.source).read_bytes()).hexdigest(),
        "scale": body.scale,
        "bones": {bone: body.rig.names[j] for bone, j in body.mapping.items()},
    }
    return document


TRUNK = ("Spine1", "Spine2", "Spine3", "Neck", "Head")


def _balance(document: dict) -> None:
    """Moves the trunk's centres of mass forward or back (in place) so that the body's
    centre of mass stands above the ankles (x = 0), as de Leva's bodies have it.

    A rig gives joints, not where the mass is: its shoulders often sit several
    centimetres behind the hips, and the arms hanging there put the centre of mass
    behind the ankles, where the tone cannot hold the standing pose (measured: a Mixamo
    rig's body drifted 7 cm back in 4 s, a CMU one fell). The trunk's mass, in front
    of the spine in a person, takes the difference."""
    origin: dict[str, np.ndarray] = {}
    moment = trunk = 0.0
    for bone in document["bones"]:
        base = origin[bone["parent"]] if bone["parent"] else np.zeros(3)
        origin[bone["name"]] = base + np.asarray(bone["offset"])
        moment += bone["mass"] * (origin[bone["name"]][0] + bone["com"][0])
        trunk += bone["mass"] if bone["name"] in TRUNK else 0.0
    shift = -moment / trunk
    for bone in document["bones"]:
        if bone["name"] in TRUNK:  # the mass only: the boxes stay (a back to lie on, a chest to lie face down on)
            bone["com"][0] = round(float(bone["com"][0] + shift), 4)
