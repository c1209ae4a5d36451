"""A skeleton file from stature, mass and sex: de Leva's segment tables applied to the paper's tree.

de Leva (1996), Table 4 (adjusted Zatsiorsky-Seluyanov), gives per sex each segment's
mass (% of body mass), length (/ stature), centre of mass (% of length from the proximal
end) and radii of gyration (% of length, sagittal / transverse / longitudinal); see
``../shared/reference/human-body.md``. The shipped ``adult-male`` file was built from the
male table at 1.75 m / 73 kg, and ``generate(1.75, 73.0, "male")`` reproduces it.

What the tables do not give, and how it scales (the male's value at 1.75 m / 73 kg):
- lengths across the body (shoulder and hip spacing, trunk widths, hand and foot sizes)
  scale with stature; thicknesses (capsule radii, trunk depth) with sqrt(mass / stature),
  which keeps a limb's density when its mass goes with body mass and its length with
  stature;
- joint heights: ankle 0.039 x stature (Winter's landmark); the shoulder 0.022 x stature
  below the top of the upper trunk (the male's, where Winter puts it at 0.818 x stature);
- the Clavicles (0.5 kg each) and Hip bones (1.0 kg each), which have no segment of their
  own, take a share of the upper and lower trunk, scaled with body mass;
- strength: the female hip, knee and ankle from Anderson et al. 2007's female values, the
  male's from its male values, both scaled by mass x stature (T = C1 m g h); every other
  torque limit, and the tone's stiffness kp, is the male's scaled by mass x stature, so
  the tone holds the same angles against gravity;
- joint ranges and axes are the same for every body.

``neck=True`` gives a skeleton of another topology: the vertex-C7 segment split into a
Neck bone (C7 to the skull base, 25 % of its length, 15 % of its mass: an estimate, as
de Leva's head includes the neck) and the Head, each with a 3-dof joint of half the range
and twice the stiffness, so that the two in series bend as far and as stiffly as one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Literal

Sex = Literal["male", "female"]

REFERENCE_STATURE, REFERENCE_MASS = 1.75, 73.0  # m, kg: the shipped male; the metres and N·m below are his
REFERENCE_MASS_STATURE = REFERENCE_STATURE * REFERENCE_MASS  # kg m, the strength and stiffness scale


@dataclass(frozen=True)
class Segment:
    """One row of de Leva's Table 4 for one sex: mass %, length / stature, CoM % from
    the proximal end, radii of gyration % of length (sagittal, transverse, longitudinal)."""

    mass_pct: float
    length: float
    com_pct: float
    gyration_pct: tuple[float, float, float]


DE_LEVA: dict[Sex, dict[str, Segment]] = {
    "male": {
        "head": Segment(6.94, 0.1395, 50.0, (30.3, 31.5, 26.1)),
        "upper_trunk": Segment(15.96, 0.0980, 30.0, (71.6, 45.4, 65.9)),
        "mid_trunk": Segment(16.33, 0.1238, 45.0, (48.2, 38.3, 46.8)),
        "lower_trunk": Segment(11.17, 0.0837, 61.2, (61.5, 55.1, 58.7)),
        "upper_arm": Segment(2.71, 0.1618, 57.7, (28.5, 26.9, 15.8)),
        "lower_arm": Segment(1.62, 0.1545, 45.7, (27.6, 26.5, 12.1)),
        "hand": Segment(0.61, 0.0495, 79.0, (62.8, 51.3, 40.1)),
        "thigh": Segment(14.16, 0.2425, 41.0, (32.9, 32.9, 14.9)),
        "shank": Segment(4.33, 0.2529, 44.0, (25.1, 24.6, 10.2)),
        "foot": Segment(1.37, 0.1482, 44.2, (25.7, 24.5, 12.4)),
    },
    "female": {
        "head": Segment(6.68, 0.1405, 48.4, (27.1, 29.5, 26.1)),
        "upper_trunk": Segment(15.45, 0.0821, 20.8, (74.6, 50.2, 71.8)),
        "mid_trunk": Segment(14.65, 0.1183, 45.1, (43.3, 35.4, 41.5)),
        "lower_trunk": Segment(12.47, 0.1046, 49.2, (43.3, 40.2, 44.4)),
        "upper_arm": Segment(2.55, 0.1586, 57.5, (27.8, 26.0, 14.8)),
        "lower_arm": Segment(1.38, 0.1523, 45.6, (26.1, 25.7, 9.4)),
        "hand": Segment(0.56, 0.0450, 74.7, (53.1, 45.4, 33.5)),
        "thigh": Segment(14.78, 0.2124, 36.1, (36.9, 36.4, 16.2)),
        "shank": Segment(4.81, 0.2528, 43.5, (26.7, 26.3, 9.2)),
        "foot": Segment(1.29, 0.1316, 40.1, (29.9, 27.9, 13.9)),
    },
}

# Anderson et al. 2007 peak isometric torques, N·m, and the body they were given for.
LEG_STRENGTH: dict[Sex, tuple[float, dict[str, tuple[float, float]]]] = {
    "male": (73.0 * 1.75, {"Hip": (202, 142), "Knee": (204, 109), "Ankle": (119, 41)}),
    "female": (60.0 * 1.65, {"Hip": (176, 123), "Knee": (154, 78), "Ankle": (101, 26)}),
}

# Every hinge dof of the paper's joints: axis (left side; the right mirrors x and z),
# range in degrees, strength (negative, positive direction) N·m and kp N·m/rad for the
# shipped male. The first dof of Hip, Knee and Ankle takes its strength from LEG_STRENGTH.
JOINT_DOFS: dict[str, list[tuple[tuple[int, int, int], tuple[float, float], tuple[float, float], float]]] = {
    "Spine2": [((0, 1, 0), (-25, 50), (250, 200), 600), ((1, 0, 0), (-20, 20), (150, 150), 600),
               ((0, 0, 1), (-20, 20), (80, 80), 300)],
    "Spine3": [((0, 1, 0), (-20, 30), (200, 150), 600), ((1, 0, 0), (-20, 20), (150, 150), 600),
               ((0, 0, 1), (-25, 25), (80, 80), 300)],
    "Shoulder": [((0, -1, 0), (-50, 170), (127, 91), 150), ((1, 0, 0), (-10, 150), (90, 90), 150),
                 ((0, 0, 1), (-80, 80), (50, 50), 60)],
    "Elbow": [((0, -1, 0), (0, 145), (70, 101), 100)],
    "Wrist": [((0, -1, 0), (-70, 80), (16, 39), 15), ((1, 0, 0), (-20, 30), (16, 16), 15)],
    "Hip": [((0, -1, 0), (-20, 125), (202, 142), 600), ((1, 0, 0), (-25, 45), (150, 150), 400),
            ((0, 0, 1), (-40, 45), (60, 60), 200)],
    "Knee": [((0, 1, 0), (0, 135), (204, 109), 600)],
    "Ankle": [((0, -1, 0), (-45, 20), (119, 41), 600), ((1, 0, 0), (-25, 35), (60, 60), 200)],
    "Neck": [((0, 1, 0), (-60, 60), (50, 50), 150), ((1, 0, 0), (-45, 45), (40, 40), 100),
             ((0, 0, 1), (-70, 70), (30, 30), 60)],
}  # fmt: skip

NECK_LENGTH_SHARE, NECK_MASS_SHARE = 0.25, 0.15  # of the vertex-C7 segment (estimates)
NECK_GYRATION_PCT = (30.0, 30.0, 25.0)  # % of the neck's length; a short cylinder (estimate)


def _r(x: float) -> float:
    return round(float(x), 4)


def _vec(*xs: float) -> list[float]:
    return [_r(x) for x in xs]


Vec = tuple[float, float, float]


@dataclass(frozen=True)
class SideLayout:
    """One side's joints in the standing reference pose, metres (x forward, y left, z up).

    hip: the thigh joint from Spine1's origin (the mid-hip point). thigh, shank: hip to
    knee, knee to ankle (the legs hang straight down). ankle_height: the ankle above the
    floor. clavicle: the clavicle's origin from Spine3's. shoulder: the shoulder joint
    from the clavicle's origin. upper_arm, lower_arm: shoulder to elbow, elbow to wrist
    (the arms hang straight down).
    """

    hip: Vec
    thigh: float
    shank: float
    ankle_height: float
    clavicle: Vec
    shoulder: Vec
    upper_arm: float
    lower_arm: float


@dataclass(frozen=True)
class Layout:
    """Where a body's joints are in the standing reference pose, metres.

    hip_height: Spine1's origin above the floor. spine2, spine3: each trunk bone's origin
    from the one below's; neck: the Head's origin (C7) from Spine3's. head: C7 to the
    vertex. sides: {"L": ..., "R": ...}. ``de_leva_layout`` gives it from stature alone;
    an imported rig gives it from its own joints (``skelevo.rigs``).
    """

    hip_height: float
    spine2: Vec
    spine3: Vec
    neck: Vec
    head: float
    sides: dict[str, SideLayout]


def de_leva_layout(sex: Sex, stature: float) -> Layout:
    """Returns the joints of de Leva's segment lengths for this sex and stature (m)."""
    seg = DE_LEVA[sex]
    s = stature / REFERENCE_STATURE

    def length(key: str) -> float:
        return seg[key].length * stature

    ankle_height = 0.039 * stature
    hip_height = ankle_height + length("shank") + length("thigh")
    # The shoulder 0.022 x stature below the suprasternale: the male's drop, from Winter's
    # shoulder height 0.818 x stature. Winter's landmarks are not by sex, and the female's
    # longer de Leva trunk would put her shoulders above the sternum at 0.818.
    sides = {
        prefix: SideLayout(
            hip=(0.0, side * 0.09 * s, 0.0),
            thigh=length("thigh"),
            shank=length("shank"),
            ankle_height=ankle_height,
            clavicle=(0.0, side * 0.02 * s, length("upper_trunk")),
            shoulder=(0.0, side * 0.17 * s, -0.022 * stature),
            upper_arm=length("upper_arm"),
            lower_arm=length("lower_arm"),
        )
        for prefix, side in (("L", 1), ("R", -1))
    }
    return Layout(
        hip_height=hip_height,
        spine2=(0.0, 0.0, length("lower_trunk")),
        spine3=(0.0, 0.0, length("mid_trunk")),
        neck=(0.0, 0.0, _spine3_length(seg, stature)),
        head=length("head"),
        sides=sides,
    )


def generate(
    stature: float, mass: float, sex: Sex, *, name: str | None = None, neck: bool = False, layout: Layout | None = None
) -> dict:
    """Returns a skeleton document (the dict a .skeleton.toml file holds) for this body.

    stature: m (1.0-2.3). mass: kg (20-200). Raises ValueError outside those ranges.
    layout: where the joints are (default: de Leva's lengths for this sex and stature);
    segment masses are de Leva's shares of ``mass`` either way, centres of mass and radii
    of gyration their shares of the layout's lengths.
    """
    if sex not in DE_LEVA:
        raise ValueError(f"sex must be 'male' or 'female', found {sex!r}")
    if not (1.0 <= stature <= 2.3 and 20.0 <= mass <= 200.0):
        raise ValueError(f"stature {stature:g} m and mass {mass:g} kg: expected 1.0-2.3 m and 20-200 kg")
    seg = DE_LEVA[sex]
    s = stature / REFERENCE_STATURE  # lengths
    w = math.sqrt((mass / REFERENCE_MASS) / s)  # thicknesses
    kg = mass / REFERENCE_MASS  # the small bones' masses
    torque = mass * stature / REFERENCE_MASS_STATURE
    leg_reference, leg_strength = LEG_STRENGTH[sex]
    leg_torque = mass * stature / leg_reference

    layout = layout or de_leva_layout(sex, stature)
    measured = {
        "lower_trunk": _norm(layout.spine2),
        "mid_trunk": _norm(layout.spine3),
        "head": layout.head,
    }

    def length(key: str, prefix: str = "L") -> float:
        side = layout.sides[prefix]
        limb = {"upper_arm": side.upper_arm, "lower_arm": side.lower_arm, "thigh": side.thigh, "shank": side.shank}
        return limb.get(key, measured.get(key, seg[key].length * stature))

    # de Leva's percentages sum to 100 +- 0.01 (rounding); normalised, the bones weigh ``mass``.
    limbs = ("upper_arm", "lower_arm", "hand", "thigh", "shank", "foot")
    total_pct = sum(seg[k].mass_pct for k in seg) + sum(seg[k].mass_pct for k in limbs)

    def seg_mass(key: str) -> float:
        return seg[key].mass_pct / total_pct * mass

    def gyration(key: str, prefix: str = "L") -> list[float]:
        return _vec(*(seg[key].gyration_pct[a] / 100 * length(key, prefix) for a in range(3)))

    def distal_com(key: str) -> float:  # distance of the CoM from the distal end, m
        return (1 - seg[key].com_pct / 100) * length(key)

    def limb_segment(key: str, prefix: str) -> dict:
        """Mass, centre of mass below the proximal joint and gyration of a limb segment."""
        com = seg[key].com_pct / 100 * length(key, prefix)
        return {"mass": _r(seg_mass(key)), "com": _vec(0, 0, -com), "gyration": gyration(key, prefix)}

    def joint(joint_name: str, kind: str, side: int = 1, *, range_scale=1.0, kp_scale=1.0) -> dict:
        dofs = []
        for k, (axis, rng, strength, kp) in enumerate(JOINT_DOFS[kind]):
            axis = (axis[0] * side, axis[1], axis[2] * side)
            if k == 0 and kind in leg_strength:
                limits = [_r(t * leg_torque) for t in leg_strength[kind]]
            else:
                limits = [_r(t * torque) for t in strength]
            dofs.append(
                {
                    "axis": list(axis),
                    "range": [_r(rng[0] * range_scale), _r(rng[1] * range_scale)],
                    "strength": limits,
                    "kp": _r(kp * torque * kp_scale),
                }
            )
        return {"name": joint_name, "dofs": dofs}

    spine3_length = _norm(layout.neck)  # Spine3's origin to C7
    # A rig's spine joints lie along its back, behind the trunk's mass: each trunk bone's
    # centre of mass stays above the mid-hip point, where de Leva's body has it, wherever
    # its joint is (behind: x below 0), and its box reaches from de Leva's front to as far
    # behind the joint as de Leva's back is behind his (a back to lie on and a chest to lie
    # face down on). Zero for a de Leva layout.
    behind2 = layout.spine2[0]
    behind3 = behind2 + layout.spine3[0]
    behind_head = behind3 + layout.neck[0]

    bones: list[dict] = [
        {
            "name": "Spine1",  # lower trunk, navel to mid-hip; frame at the mid-hip point
            "parent": "",
            "offset": _vec(0, 0, layout.hip_height),
            "mass": _r(seg_mass("lower_trunk") - 2 * 1.0 * kg),
            "com": _vec(0, 0, distal_com("lower_trunk")),
            "gyration": gyration("lower_trunk"),
            "joint": {"name": "Spine1", "type": "free"},
            "geoms": [{"type": "box", "pos": _vec(-0.01 * s, 0, 0.04 * s), "size": _vec(0.09 * w, 0.14 * s, 0.10 * s)}],
        },
        {
            "name": "Spine2",  # mid trunk, xiphoid to navel
            "parent": "Spine1",
            "offset": _vec(*layout.spine2),
            "mass": _r(seg_mass("mid_trunk")),
            "com": _vec(0 - behind2, 0, distal_com("mid_trunk")),
            "gyration": gyration("mid_trunk"),
            "joint": joint("Spine2", "Spine2"),
            "geoms": [
                {
                    "type": "box",
                    "pos": _vec(0 - behind2 / 2, 0, length("mid_trunk") / 2),
                    "size": _vec(0.095 * w + abs(behind2) / 2, 0.14 * s, length("mid_trunk") / 2),
                }
            ],
        },
        {
            "name": "Spine3",  # upper trunk, suprasternale to xiphoid, extended to C7 height
            "parent": "Spine2",
            "offset": _vec(*layout.spine3),
            "mass": _r(seg_mass("upper_trunk") - 2 * 0.5 * kg),
            "com": _vec(0 - behind3, 0, distal_com("upper_trunk")),
            "gyration": gyration("upper_trunk"),
            "joint": joint("Spine3", "Spine3"),
            "geoms": [
                {
                    "type": "box",
                    "pos": _vec(0 - behind3 / 2, 0, spine3_length / 2),
                    "size": _vec(0.10 * w + abs(behind3) / 2, 0.16 * s, spine3_length / 2),
                }
            ],
        },
    ]
    for prefix, side in (("L", 1), ("R", -1)):
        lay = layout.sides[prefix]
        clavicle_end = lay.shoulder
        bones += [
            {
                "name": f"{prefix}-Clavicle",
                "parent": "Spine3",
                "offset": _vec(*lay.clavicle),
                "mass": _r(0.5 * kg),
                "com": _vec(*(c / 2 for c in clavicle_end)),
                "gyration": _vec(0.03 * s, 0.01 * s, 0.03 * s),
                "geoms": [
                    {
                        "type": "capsule",
                        "fromto": _vec(0, 0, 0, *clavicle_end),
                        "size": _vec(0.025 * w),
                    }
                ],
            },
            {
                "name": f"{prefix}-UpperArm",
                "parent": f"{prefix}-Clavicle",
                "offset": _vec(*clavicle_end),
                **limb_segment("upper_arm", prefix),
                "joint": joint(f"{prefix}-Shoulder", "Shoulder", side),
                "geoms": [_capsule(0.02 * s, lay.upper_arm - 0.02 * s, 0.045 * w)],
            },
            {
                "name": f"{prefix}-LowerArm",
                "parent": f"{prefix}-UpperArm",
                "offset": _vec(0, 0, -lay.upper_arm),
                **limb_segment("lower_arm", prefix),
                "joint": joint(f"{prefix}-Elbow", "Elbow", side),
                "geoms": [_capsule(0.02 * s, lay.lower_arm - 0.02 * s, 0.035 * w)],
            },
            {
                "name": f"{prefix}-Hand",
                "parent": f"{prefix}-LowerArm",
                "offset": _vec(0, 0, -lay.lower_arm),
                **limb_segment("hand", prefix),
                "joint": joint(f"{prefix}-Wrist", "Wrist", side),
                "geoms": [{"type": "box", "pos": _vec(0, 0, -0.06 * s), "size": _vec(0.02 * w, 0.045 * s, 0.06 * s)}],
            },
            {
                "name": f"{prefix}-Hip",
                "parent": "Spine1",
                "offset": _vec(*lay.hip),
                "mass": _r(1.0 * kg),
                "com": _vec(-0.04 * s, 0, -0.03 * s),
                "gyration": _vec(0.05 * s, 0.05 * s, 0.05 * s),
                "geoms": [{"type": "sphere", "pos": _vec(-0.05 * s, 0, -0.04 * s), "size": _vec(0.075 * w)}],
            },
            {
                "name": f"{prefix}-UpperLeg",
                "parent": f"{prefix}-Hip",
                "offset": [0.0, 0.0, 0.0],
                **limb_segment("thigh", prefix),
                "joint": joint(f"{prefix}-Hip", "Hip", side),
                "geoms": [_capsule(0.05 * s, lay.thigh - 0.044 * s, 0.07 * w)],
            },
            {
                "name": f"{prefix}-LowerLeg",
                "parent": f"{prefix}-UpperLeg",
                "offset": _vec(0, 0, -lay.thigh),
                **limb_segment("shank", prefix),
                "joint": joint(f"{prefix}-Knee", "Knee"),
                "geoms": [_capsule(0.03 * s, lay.shank - 0.043 * s, 0.05 * w)],
            },
            _foot(
                prefix,
                side,
                seg,
                stature,
                s,
                w,
                seg_mass("foot"),
                lay,
                joint(f"{prefix}-Ankle", "Ankle", side),
            ),
        ]
    bones += _head(seg, layout, stature, s, seg_mass("head"), neck, joint, behind_head)
    for index, bone in enumerate(bones, 1):
        bone["index"] = index
    sex_word = "female" if sex == "female" else "male"
    return {
        "name": name or f"{sex_word}-{stature:g}m-{mass:g}kg" + ("-neck" if neck else ""),
        "stature": _r(stature),
        "mass": _r(mass),
        "sex": sex,
        "feet": ["L-Foot", "R-Foot"],
        "hips": ["L-Hip", "R-Hip"],
        "head": "Head",
        "hands": ["L-Hand", "R-Hand"],
        "bones": [{"index": b.pop("index"), **b} for b in bones],
    }


def _capsule(start: float, end: float, radius: float) -> dict:
    """Returns a capsule hanging down the bone's z axis from -start to -end, m."""
    return {"type": "capsule", "fromto": _vec(0, 0, -start, 0, 0, -end), "size": _vec(radius)}


def _foot(prefix, side, seg, stature, s, w, foot_mass, lay: SideLayout, joint) -> dict:
    ankle_height = lay.ankle_height
    foot = seg["foot"]
    foot_length = foot.length * stature
    heel = 0.06 / 0.259 * foot_length  # heel behind the ankle, the male's share of foot length
    half_height = 0.030 / 0.06825 * ankle_height  # the sole lies at the floor when standing
    return {
        "name": f"{prefix}-Foot",
        "parent": f"{prefix}-LowerLeg",
        "offset": _vec(0, 0, -lay.shank),
        "mass": _r(foot_mass),
        "com": _vec(-heel + foot.com_pct / 100 * foot_length, 0, -0.035 * s),
        # The foot lies along x: its longitudinal radius is about x, sagittal about z.
        "gyration": _vec(*(foot.gyration_pct[a] / 100 * foot_length for a in (2, 1, 0))),
        "joint": joint,
        "geoms": [
            {
                "type": "box",
                "pos": _vec(foot_length / 2 - heel, 0, -(ankle_height - half_height)),
                "size": _vec(foot_length / 2, 0.0475 * s, half_height),
            }
        ],
    }


def _head(seg, layout: Layout, stature, s, head_mass, neck, joint, behind: float) -> list[dict]:
    head = seg["head"]
    length = layout.head
    com_from_c7 = (1 - head.com_pct / 100) * length
    # The male's skull in its segment: 0.10 / 0.244 of de Leva's length across, its top at
    # the vertex (a rig's neck joint may sit lower than C7: its skull is not the larger).
    radius = 0.10 / 0.244 * head.length * stature
    sphere_z = length - radius
    gyr = [g / 100 * length for g in head.gyration_pct]
    if not neck:
        return [
            {
                "name": "Head",  # vertex to C7; frame at the neck joint (C7 height)
                "parent": "Spine3",
                "offset": _vec(*layout.neck),
                "mass": _r(head_mass),
                "com": _vec(0 - behind, 0, com_from_c7),
                "gyration": _vec(*gyr),
                "joint": joint("Neck", "Neck"),
                "geoms": [{"type": "sphere", "pos": _vec(0.01 * s - behind, 0, sphere_z), "size": _vec(radius)}],
            }
        ]
    # Split: the neck a uniform rod from C7, the head the rest, keeping the segment's
    # centre of mass and its inertia about that point (parallel axes).
    neck_length, neck_mass = NECK_LENGTH_SHARE * length, NECK_MASS_SHARE * head_mass
    skull_mass = head_mass - neck_mass
    neck_com = neck_length / 2
    skull_com = (head_mass * com_from_c7 - neck_mass * neck_com) / skull_mass  # from C7
    neck_gyr = [g / 100 * neck_length for g in NECK_GYRATION_PCT]
    skull_gyr = []
    for axis in range(3):
        total = head_mass * gyr[axis] ** 2
        lever_neck = 0.0 if axis == 2 else (com_from_c7 - neck_com) ** 2
        lever_skull = 0.0 if axis == 2 else (skull_com - com_from_c7) ** 2
        rest = total - neck_mass * (neck_gyr[axis] ** 2 + lever_neck) - skull_mass * lever_skull
        skull_gyr.append(math.sqrt(rest / skull_mass))
    return [
        {
            "name": "Neck",  # C7 to the skull base
            "parent": "Spine3",
            "offset": _vec(*layout.neck),
            "mass": _r(neck_mass),
            "com": _vec(0, 0, neck_com),
            "gyration": _vec(*neck_gyr),
            "joint": joint("Neck", "Neck", range_scale=0.5, kp_scale=2.0),
            "geoms": [{"type": "capsule", "fromto": _vec(0, 0, 0, 0, 0, neck_length), "size": _vec(0.05 * s)}],
        },
        {
            "name": "Head",  # skull base to vertex; frame at the upper neck joint
            "parent": "Neck",
            "offset": _vec(0, 0, neck_length),
            "mass": _r(skull_mass),
            "com": _vec(0 - behind, 0, skull_com - neck_length),
            "gyration": _vec(*skull_gyr),
            "joint": joint("Head", "Neck", range_scale=0.5, kp_scale=2.0),
            "geoms": [
                {"type": "sphere", "pos": _vec(0.01 * s - behind, 0, sphere_z - neck_length), "size": _vec(radius)}
            ],
        },
    ]


def _norm(v: Vec) -> float:
    return math.sqrt(sum(c * c for c in v))


def _spine3_length(seg, stature) -> float:
    """Returns the length of Spine3, from the xiphoid to C7, m."""
    hip_height = (0.039 + seg["shank"].length + seg["thigh"].length) * stature
    return (
        stature
        - seg["head"].length * stature
        - hip_height
        - (seg["lower_trunk"].length + seg["mid_trunk"].length) * stature
    )


def _inline(value) -> str:
    """Returns a value as inline TOML: numbers, strings, arrays and inline tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string of printable text is a TOML basic string
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_inline(v)}" for k, v in value.items()) + " }"
    return "[" + ", ".join(_inline(v) for v in value) + "]"


def to_toml(document: dict) -> str:
    """Returns a skeleton document as the text of a .skeleton.toml file, laid out as the
    shipped ones: one ``[[bones]]`` table per bone, a joint's dofs one per line."""
    lines = [
        f"# {document['name']}: the paper's skeleton for a {document['sex']} of {document['stature']:g} m "
        f"and {document['mass']:g} kg,",
        (
            f"# built by `skelevo skeleton --from` on the joints of the rig {document['rig']['file']}; masses, centres"
            " of mass and radii of gyration from de Leva (1996) Table 4 (see skelevo/rigs/body.py)."
            if "rig" in document
            else "# generated by `skelevo skeleton` from de Leva (1996) Table 4 (see skelevo/anthropometry.py)."
        ),
        "# Frames at each bone's proximal joint, x forward, y left, z up. Units: m, kg, degrees, N·m.",
        "",
    ]
    tables = {k: v for k, v in document.items() if isinstance(v, dict)}  # e.g. an imported rig's [rig]
    lines += [f"{k} = {_inline(v)}" for k, v in document.items() if k != "bones" and k not in tables]
    for bone in document["bones"]:
        lines += ["", "[[bones]]"]
        lines += [f"{k} = {_inline(v)}" for k, v in bone.items() if k != "joint" or "dofs" not in v]
        joint = bone.get("joint")
        if joint is not None and "dofs" in joint:
            lines += ["[bones.joint]", f"name = {_inline(joint['name'])}", "dofs = ["]
            lines += [f"  {_inline(d)}," for d in joint["dofs"]]
            lines.append("]")
    for key, table in tables.items():
        lines += ["", f"[{key}]"] + [f"{k} = {_inline(v)}" for k, v in table.items() if not isinstance(v, dict)]
        for sub, values in ((k, v) for k, v in table.items() if isinstance(v, dict)):
            lines += [f"[{key}.{sub}]"] + [f"{k} = {_inline(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"
