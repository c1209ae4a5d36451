"""Which rig joint is which of the paper's bones (Table I): from names, structure or a file.

The limbs are found by name, in the conventions a rig importer meets (Mixamo
``mixamorig:LeftUpLeg``, CMU ``LeftUpLeg``, Rigify / Blender ``thigh.L`` and ``DEF-thigh.L``,
Unreal ``thigh_l``, VRM ``leftUpperLeg``, SMPL ``left_hip``, 3ds Max ``Bip01 L Thigh``):
the side from a left / right word or letter, the rest of the name against each limb
segment's words. The trunk is found by structure, which is the same in every convention:
the hips are where the legs meet, the chest where the arms meet, and the joints on the
path from the hips up to the head are the spine (``skelevo.rigs.body`` chooses which of
them bend). A VRM avatar's glTF carries its author's own table of humanoid roles (the
``VRMC_vrm`` extension of VRM 1.0, ``VRM`` of 0.x): where a file has one, its roles
take precedence over the names. A mapping file names what neither gives (a rig of
``Joint1…`` or unnamed nodes)::

    # skelevo bone = rig joint (a glTF node without a name is "node<index>")
    [bones]
    L-UpperLeg = "node7"
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np

from skelevo.errors import ConfigError
from skelevo.rigs.reading import Rig

SIDES = ("L", "R")
LIMB_SEGMENTS = ("Clavicle", "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")
REQUIRED_SEGMENTS = ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")
TRUNK_BONES = ("Spine1", "Spine2", "Spine3", "Head")
MAPPABLE = TRUNK_BONES + tuple(f"{side}-{segment}" for side in SIDES for segment in LIMB_SEGMENTS)

# Each limb segment's words, once the side and separators are stripped and the name is
# lower case. Ambiguous words are resolved below: "shoulder" is the clavicle beside an
# "arm", the upper arm beside a "collar" (SMPL); "hip" the thigh only with nothing better.
WORDS = {
    "UpperLeg": ("upleg", "upperleg", "thigh", "femur"),
    "LowerLeg": ("leg", "lowerleg", "shin", "calf", "knee", "shank", "crus"),
    "Foot": ("foot", "ankle"),
    "Clavicle": ("clavicle", "collar", "shoulder"),
    "UpperArm": ("arm", "upperarm", "humerus"),
    "LowerArm": ("forearm", "lowerarm", "elbow"),
    "Hand": ("hand", "wrist"),
}
HEAD_WORDS = ("head",)

_PREFIXES = re.compile(r"^(def|org|bip0*1|bip)[-_. ]+", re.IGNORECASE)
_SIDE_FORMS = (
    re.compile(r"^(?P<side>left|right)(?=[A-Z_.\- ]|[a-z])", re.IGNORECASE),  # LeftUpLeg, left_hip, leftUpperLeg
    re.compile(r"^(?P<side>[LR])(?=[A-Z_.\- ])"),  # LHipJoint, L_Hip, L Thigh
    re.compile(r"[_.\- ](?P<side>[lLrR]|left|right|Left|Right)$"),  # thigh.L, thigh_l, Thigh L
    re.compile(r"[_.\- ](?P<side>[LR])[_.\- ]"),  # Bip01 L Thigh (after the prefix), thigh_L_01
)


def name_parts(name: str) -> tuple[str | None, str]:
    """Returns (side "L", "R" or None, the rest of the name: lower case, letters and digits)."""
    short = re.split(r"[:|]", name)[-1]
    short = re.sub(r"\.\d{3}$", "", short)  # Blender's .001 duplicates
    short = _PREFIXES.sub("", short)
    side = None
    for form in _SIDE_FORMS:
        match = form.search(short)
        if match:
            side = "L" if match["side"][0] in "lL" else "R"
            short = short[: match.start("side")] + short[match.end("side") :]
            break
    return side, re.sub(r"[^a-z0-9]", "", short.lower())


def names_map(rig: Rig) -> dict[str, int]:
    """Returns {skelevo bone: rig joint} for the limb segments and the head its names give.

    Where two joints give the same segment (Rigify's thigh.L and thigh.L.001), the one
    nearest the root is the segment's joint; the others are carried by it."""
    found: dict[tuple[str | None, str], list[int]] = {}
    for j, name in enumerate(rig.names):
        found.setdefault(name_parts(name), []).append(j)

    def first(side: str | None, words: tuple[str, ...]) -> int | None:
        hits = [j for word in words for j in found.get((side, word), [])]
        return min(hits, key=rig.depth) if hits else None

    out: dict[str, int] = {}
    for side in SIDES:
        words = dict(WORDS)
        has_arm = first(side, WORDS["UpperArm"]) is not None
        if not has_arm and first(side, ("collar", "clavicle")) is not None:  # SMPL: shoulder is the upper arm
            words["UpperArm"] = ("shoulder",)
            words["Clavicle"] = ("collar", "clavicle")
        if first(side, WORDS["UpperLeg"]) is None:  # SMPL: hip is the thigh joint
            words["UpperLeg"] = ("hip",)
        if first(side, ("ankle",)) is not None:  # SMPL: ankle is the foot, foot the toes
            words["Foot"] = ("ankle",)
        for segment in LIMB_SEGMENTS:
            j = first(side, words[segment])
            if j is not None:
                out[f"{side}-{segment}"] = j
    head = first(None, HEAD_WORDS)
    if head is not None:
        out["Head"] = head
    return out


def read_map_file(path: str | Path, rig: Rig) -> dict[str, int]:
    """Returns {skelevo bone: rig joint} of a mapping file; ConfigError naming the file,
    key and line for an unknown bone or joint."""
    path = Path(path)
    try:
        text = path.read_text()
        data = tomllib.loads(text)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: not a TOML mapping file ({exc})") from None
    bones = data.get("bones")
    if not isinstance(bones, dict) or set(data) - {"bones"}:
        raise ConfigError(f"{path}: expected one [bones] table of skelevo bone = rig joint")

    def line_of(key: str) -> int:
        for number, line in enumerate(text.splitlines(), 1):
            if re.match(rf"\s*\"?{re.escape(key)}\"?\s*=", line):
                return number
        return 1

    out = {}
    for bone, joint in bones.items():
        where = f"{path}: line {line_of(bone)}: bones.{bone}"
        if bone not in MAPPABLE:
            raise ConfigError(f"{where}: unknown skelevo bone (expected one of {', '.join(MAPPABLE)})")
        if not isinstance(joint, str) or joint not in rig.names:
            raise ConfigError(f"{where}: the rig {rig.source} has no joint {joint!r}")
        out[bone] = rig.index(joint)
    return out


# VRM's humanoid roles that are skelevo bones (its chest, spine and neck are found by
# structure, as for every rig: the chest where the arms meet).
VRM_ROLES = {"hips": "Spine1", "head": "Head"} | {
    f"{word}{role}": f"{side}-{segment}"
    for side, word in (("L", "left"), ("R", "right"))
    for role, segment in (
        ("Shoulder", "Clavicle"), ("UpperArm", "UpperArm"), ("LowerArm", "LowerArm"), ("Hand", "Hand"),
        ("UpperLeg", "UpperLeg"), ("LowerLeg", "LowerLeg"), ("Foot", "Foot"),
    )
}  # fmt: skip


def humanoid_map(rig: Rig) -> dict[str, int]:
    """Returns {skelevo bone: rig joint} from a VRM avatar's humanoid table (glTF
    extension ``VRMC_vrm``, VRM 1.0: humanBones {role: {node}}; ``VRM``, 0.x: humanBones
    [{bone, node}]); {} for a file without one. ConfigError naming the file for a table
    that is not one."""
    extensions = rig.gltf.document.get("extensions", {}) if rig.gltf is not None else {}
    try:
        if "VRMC_vrm" in extensions:
            table = extensions["VRMC_vrm"]["humanoid"]["humanBones"]
            nodes = {role: bone["node"] for role, bone in table.items()}
        elif "VRM" in extensions:
            nodes = {bone["bone"]: bone["node"] for bone in extensions["VRM"]["humanoid"]["humanBones"]}
        else:
            return {}
    except (KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(f"{rig.source}: its VRM humanoid table is broken ({type(exc).__name__}: {exc})") from None
    joint_of = {node: j for j, node in enumerate(rig.gltf.nodes)}
    return {VRM_ROLES[role]: joint_of[node] for role, node in nodes.items() if role in VRM_ROLES and node in joint_of}


def bone_map(rig: Rig, given: dict[str, int] | None = None) -> dict[str, int]:
    """Returns {skelevo bone: rig joint} for every limb segment (clavicles where the rig
    has them), the hips (Spine1), the chest (Spine3) and the head: from the names (or,
    when they say nothing, the tree), then a VRM humanoid table's roles, then ``given``
    (a mapping file's), each taking precedence over the one before. ConfigError, one line
    naming the rig, for a rig that is not a humanoid or lacks a limb."""
    named = names_map(rig)
    mapping = {**(named or structure_map(rig)), **humanoid_map(rig), **(given or {})}
    missing = [f"{side}-{s}" for side in SIDES for s in REQUIRED_SEGMENTS if f"{side}-{s}" not in mapping]
    if "Head" not in mapping:
        missing.append("Head")
    if missing:
        found = ", ".join(f"{bone}={rig.names[j]}" for bone, j in mapping.items()) or "nothing"
        raise ConfigError(
            f"{rig.source}: not a humanoid skelevo can map: no joint for {', '.join(missing)} "
            f"(found {found}); name them in a mapping file ({{map_file}})",
            mentions=("map_file",),
        )
    for side in SIDES:  # each limb a chain, proximal to distal
        for chain in (("Clavicle", "UpperArm", "LowerArm", "Hand"), ("UpperLeg", "LowerLeg", "Foot")):
            present = [f"{side}-{s}" for s in chain if f"{side}-{s}" in mapping]
            for upper, lower in zip(present, present[1:], strict=False):
                if not rig.is_below(mapping[lower], mapping[upper]):
                    raise ConfigError(
                        f"{rig.source}: {lower} ({rig.names[mapping[lower]]}) does not hang below "
                        f"{upper} ({rig.names[mapping[upper]]}); fix the mapping ({{map_file}})",
                        mentions=("map_file",),
                    )
    hips = mapping.get("Spine1", _common_ancestor(rig, mapping["L-UpperLeg"], mapping["R-UpperLeg"]))
    chest = mapping.get("Spine3", _common_ancestor(rig, mapping["L-UpperArm"], mapping["R-UpperArm"]))
    if hips < 0 or chest < 0 or not rig.is_below(chest, hips) or not rig.is_below(mapping["Head"], chest):
        raise ConfigError(
            f"{rig.source}: not a humanoid: the arms must branch from a chest above the hips where the "
            "legs branch, and the head hang from that chest"
        )
    mapping["Spine1"], mapping["Spine3"] = hips, chest
    return mapping


def structure_map(rig: Rig) -> dict[str, int]:
    """Returns {skelevo bone: rig joint} guessed from the tree alone, for a rig whose names
    give nothing ({} when the tree is not a humanoid's): the hips are the first joint
    with three chains below it (two legs, and the spine to a joint with three chains of
    its own: two arms and the neck); up is hips to chest, forward the way the toes point,
    left their cross product (x forward, y left, z up). Each leg's chain is thigh, shin,
    foot; each arm's the last three joints before its hand's children (a fourth above:
    the clavicle); the head the neck chain's last joint. Joints at their parent's place
    (CMU's LHipJoint) are skipped. On the three test rigs it gives what their names or
    mapping file give, for every bone both name."""
    position = rig.rest[:, :3, 3]
    scale = float(np.ptp(position, axis=0).max()) or 1.0

    def chain(j: int) -> list[int]:  # down the longest branch, skipping joints at their parent's place
        out = []
        while True:
            if np.linalg.norm(position[j] - position[rig.parents[j]]) > 0.01 * scale:
                out.append(j)
            children = rig.children(j)
            if not children:
                return out
            j = max(children, key=lambda c: (_height(rig, c), -c))

    def branches(j: int) -> list[int]:
        return [c for c in rig.children(j) if _height(rig, c) >= 1]

    for hips in range(len(rig.names)):
        below = branches(hips)
        with_chest = [c for c in below if any(len(branches(k)) == 3 for k in [c, *_descendants(rig, c)])]
        if len(below) != 3 or len(with_chest) != 1:
            continue
        spine = with_chest[0]
        chest = next(k for k in [spine, *_descendants(rig, spine)] if len(branches(k)) == 3)
        legs = [chain(c) for c in below if c != spine]
        arms_and_neck = sorted((chain(c) for c in branches(chest)), key=len)
        neck, arms = arms_and_neck[0], arms_and_neck[1:]
        if min(len(leg) for leg in legs) < 3 or min(len(arm) for arm in arms) < 3:
            continue
        up = position[chest] - position[hips]
        toe = legs[0][3] if len(legs[0]) > 3 else legs[0][2]
        forward = position[toe] - position[legs[0][2]]
        forward -= np.dot(forward, up) / np.dot(up, up) * up
        left = np.cross(up, forward)
        head = neck[-1]
        if not rig.children(head) and len(rig.children(int(rig.parents[head]))) > 1:
            head = int(rig.parents[head])  # a head-top end beside the eyes: the head is their parent
        out = {"Spine1": hips, "Spine3": chest, "Head": head}
        for leg in legs:
            side = "L" if np.dot(position[leg[0]] - position[hips], left) > 0 else "R"
            out.update({f"{side}-UpperLeg": leg[0], f"{side}-LowerLeg": leg[1], f"{side}-Foot": leg[2]})
        for arm in arms:
            side = "L" if np.dot(position[arm[-1]] - position[chest], left) > 0 else "R"
            hand = next((k for k in arm if len(rig.children(k)) > 1), arm[-1])  # the fingers branch at the hand
            k = arm.index(hand)
            if k < 2:
                continue
            out.update({f"{side}-UpperArm": arm[k - 2], f"{side}-LowerArm": arm[k - 1], f"{side}-Hand": hand})
            if k >= 3:
                out[f"{side}-Clavicle"] = arm[k - 3]
        return out
    return {}


def _height(rig: Rig, j: int) -> int:
    """Returns how many joints the longest chain below j has."""
    children = rig.children(j)
    return 1 + max((_height(rig, c) for c in children), default=0) if children else 0


def _descendants(rig: Rig, j: int) -> list[int]:
    return [k for k in range(len(rig.names)) if rig.is_below(k, j)]


def _common_ancestor(rig: Rig, a: int, b: int) -> int:
    """Returns the nearest joint both hang below (-1: none)."""
    above_a = set()
    while a >= 0:
        a = int(rig.parents[a])
        above_a.add(a)
    while b >= 0:
        b = int(rig.parents[b])
        if b in above_a:
            return b
    return -1


def describe(rig: Rig, mapping: dict[str, int]) -> str:
    """Returns the map on one line: ``Spine1=Hips, ...`` in Table I's order."""
    return ", ".join(f"{bone}={rig.names[mapping[bone]]}" for bone in MAPPABLE if bone in mapping)
