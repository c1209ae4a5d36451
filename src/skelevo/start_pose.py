"""Start poses found, not hand-set: joint angles that put named body parts on the floor.

A task names its start by a posture (a template of joint angles and root pitch to start
from: ``POSTURES``) and the parts that must rest on the floor (``config.PARTS``, resolved
by ``skelevo.parts``, the same parts a stage goal names). ``find_start_pose`` searches,
for the body it is given, a few angles of the template (root pitch; hip flexion and
abduction, knee, spine, shoulder and elbow flexion, the same on both sides) until

- every named part is down: its lowest point within ``KINEMATIC_TOLERANCE`` of the
  body's lowest point (the pose is then put on the floor, as ``model.pose_qpos`` does);
- no two bones that are not joined by one joint overlap (bones rigidly attached, such as
  the hip bones to the pelvis, count as their parent): no such pair penetrates more than
  ``OVERLAP_TOLERANCE`` deeper than it does in the standing reference pose (the simple
  shapes of a hand and a thigh touch there; that is the body, not the pose);
- the centre of mass is over the support polygon of those parts, a margin in;

and then checks it in physics: the pose settles for ``poses.settle_time`` under gravity,
contacts and the tone holding it (that state is the start), and must then stay at rest
for ``CHECK_TIME`` more (the root's speeds below ``physics.static_speed``, its drift
below ``STILL_DRIFT``), with every named part within ``fitness.ground_tolerance`` of the
floor, no bones overlapping and the trunk not rolled. A pose that fails is searched again
with a wider balance margin and a clearance between bones (``ATTEMPTS``).

A seated start (``seat``, the chair) puts its contacts (the feet) on the floor with the
centre of mass over them and the buttocks, then settles the pose on a seat put under the
buttocks, as the scene will put it; there it may rock in place, but not drift or roll.

The search is fixed: a compass search from the template (the best of a step up or down
per angle, the step halved when none helps), then Nelder-Mead from there; deterministic,
no random numbers. Nothing here names a bone: parts come from ``skelevo.parts`` (the
skeleton file's roles and tree), joint roles from the limb chains (knee, hip above a foot;
elbow, shoulder above a hand; the spine from the root to the chest).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from skelevo.config import PARTS, Config, KeyPoseConfig, PoseConfig
from skelevo.errors import ConfigError
from skelevo.model import BuiltModel, build_model, pose_qpos, seat_under_hips, self_collision_pairs
from skelevo.parts import Part, capsule_end, end_capsule, resolve_parts
from skelevo.skeleton import Bone, Joint, Skeleton

KINEMATIC_TOLERANCE = 0.005  # m, a part this close to the body's lowest point is down in the searched pose
OVERLAP_TOLERANCE = 0.005  # m, penetration allowed between two bones beyond the standing pose's
MAX_ROLL = 15.0  # degrees the trunk may turn while settling and still count as resting where it was put
CHECK_TIME = 2.0  # s after the settling over which the pose must stay at rest ...
STILL_DRIFT = 0.01  # m, ... its root moving less than this


# Posture templates in joint roles (degrees; one angle per dof of the role's joint, the
# same on both sides: the skeleton files mirror the axes). ``spine`` is a total flexion
# shared over the spine's joints in proportion to their flexion range; ``neck`` likewise.
# ``bounds``: {(role, dof): degrees}, the most the search moves that angle from the template.
POSTURES: dict[str, dict] = {
    # Today's floor-sit start (docs/method.md, "Seat"): a deep crouch on the heels leaning
    # back on the hands, the buttocks just above the floor.
    "crouch": {
        "root_pitch": -10.0,
        "hip": [120.0, 30.0, 0.0],
        "knee": [135.0],
        "ankle": [5.0, 0.0],
        "spine": 80.0,
        "shoulder": [30.0, 10.0, 0.0],
        "elbow": [30.0],
        "fixed": [("knee", 0)],  # at the end of its range: the heels under the buttocks
        "lean": True,  # the centre of mass as far forward over the feet as it rests (a rise needs it there)
        # m: the trunk's boxes may press this far into the legs' capsules (belly and chest on
        # the thighs and knees; the shipped crouch does 4.8 cm). With 0.5 cm, as elsewhere, the
        # trunk cannot fold down, the body leans back on its hands and no random vector stands
        # (adult-male 0 of 100; docs/method.md, "Start poses found"). Kept with
        # physics.self_collision: the placed pose is then a target the trunk's contacts stop
        # short of (it settles on the legs' surface), as the shipped crouch's is.
        "trunk_on_legs": 0.05,
    },
    # Seated on the ground (the paper's start): knees up, the pelvis tilted back, the
    # hands behind the hips.
    "floor-sit": {
        "root_pitch": -25.0,
        "hip": [95.0, 10.0, 0.0],
        "knee": [110.0],
        "ankle": [10.0, 0.0],
        "spine": 30.0,
        "shoulder": [-30.0, 10.0, 0.0],
        "elbow": [10.0],
    },
    # Lying on the back, arms at the sides (a little out, clear of the hips).
    "supine": {"root_pitch": -90.0, "shoulder": [0.0, 10.0, 0.0]},
    # Lying face down, arms at the sides, the knees a little bent.
    "prone": {
        "root_pitch": 90.0,
        "knee": [20.0],
        "shoulder": [0.0, 10.0, 0.0],
        # degrees each hip may abduct from the template (the legs a little apart, as a person
        # lies). Unbounded, the compass search's 16-degree steps spread the legs 18-32 degrees
        # each on six of the thirteen bodies and rigs measured (a frog's pose: adult-female 28,
        # the CMU rig 31), though a few degrees put the knees down too, and the CMU rig never
        # rolled over from there (0 of 3 seeds). Those within the bound stay as they were
        # (docs/method.md, "Start poses found").
        "bounds": {("hip", 1): 15.0},
    },
    # Seated on a chair at the start of a sit-to-stand (its flexion-momentum phase): thighs
    # level, the feet drawn back under the knees, the trunk bent forward, the arms forward.
    # Searched with ``seat``: the seat is then put under the buttocks of the pose found.
    "chair": {
        "root_pitch": 0.0,
        "hip": [90.0, 0.0, 0.0],
        "knee": [120.0],
        "ankle": [20.0, 0.0],
        "spine": 80.0,
        "shoulder": [45.0, 10.0, 0.0],
        "elbow": [20.0],
        # m: the belly may press into the thighs, as in the crouch (with 0.5 cm the heavy
        # bodies' forward lean is refused: male 2.00 m / 120 kg, 1.1 cm after settling).
        "trunk_on_legs": 0.05,
    },
}
CONTACTS: dict[str, tuple[str, ...]] = {  # what each posture puts down, unless a task says otherwise
    "crouch": ("heels", "hands"),
    "floor-sit": ("buttocks", "heels", "hands"),
    "supine": ("back", "buttocks", "heels"),
    "prone": ("trunk", "head", "knees"),
    "chair": ("feet",),  # on the floor; the buttocks on the seat
}

# The angles the search moves: (role, dof), or "root" for the root's pitch, or "spine"
# (or "neck", tried last: _search_start_pose) for a flexion shared over those joints.
FREE_ANGLES = ("root", ("hip", 0), ("hip", 1), ("knee", 0), ("ankle", 0), "spine", ("shoulder", 0), ("elbow", 0))
# A body whose legs differ (an imported rig's may, by centimetres) cannot put both feet
# down with the same angles on both sides: the second leg's hip, knee and ankle flexion
# then also move on their own. Mirrored legs (every de Leva body) search as before.
ONE_SIDE_ANGLES = (("hip", 0, 1), ("knee", 0, 1), ("ankle", 0, 1))
START_STEP = 16.0  # degrees, the compass search's first step
END_STEP = 0.25  # degrees, its last
CONTACT_SCALE = 0.002  # m, the scale of a part's height (and of the balance margin) in the search's cost
OVERLAP_SCALE = 0.001  # m, the scale of an overlap in it
OVERLAP_SLACK = 0.001  # m, what the search may leave of an overlap beyond the tolerance
LEAN_WEIGHT = 10.0  # cost per metre the centre of mass is behind the feet, for postures that lean forward
ATTEMPTS = ((0.03, 0.0), (0.06, 0.01), (0.12, 0.02), (0.18, 0.03))
# (balance margin, clearance), m, of each search in turn until one rests in physics: a
# pose whose centre of mass is near the edge of its support can roll, and one whose bones
# just touch can sink into each other as the tone gives under the body's weight.
REGULARISATION = 0.002  # cost per degree of departure from the template (breaks ties near it)


@dataclass(frozen=True)
class FoundPose:
    """A start pose found for one body.

    pose: the joint angles (degrees) and root pitch, for ``poses.seated``.
    settled_state: (nstate,) mjSTATE_FULLPHYSICS after settling, time 0 (what
    ``initial_pose.make_initial_pose`` gives for this pose). contacts_reached: per named
    part, the height of its highest item (e.g. the higher hand) above the floor after
    settling, m. overlap: the deepest penetration between two bones beyond the standing
    pose's, placed or settled, m (at most OVERLAP_TOLERANCE + OVERLAP_SLACK).
    evaluations: poses tried by the search.
    """

    pose: PoseConfig
    settled_state: np.ndarray
    contacts_reached: dict[str, float]
    overlap: float
    evaluations: int

    def record(self) -> dict:
        """Returns what the run directory keeps of it (``start_pose.json``): root pitch and
        joint angles (degrees), each part's height after settling and the overlap (m, to
        0.1 mm), and the poses tried. Deterministic, so a replay can compare it."""
        return {
            "root_pitch_deg": self.pose.root_pitch,
            "joints_deg": {name: list(angles) for name, angles in self.pose.joints.items()},
            "contacts_m": {part: round(h, 4) for part, h in self.contacts_reached.items()},
            "overlap_m": round(self.overlap, 4),
            "tries": self.evaluations,
        }


def check_posture(name: str, key: str) -> None:
    """Raises ConfigError naming ``key`` unless ``name`` is one of ``POSTURES``."""
    if name not in POSTURES:
        raise ConfigError(f"{key}: unknown posture {name!r}; postures are {', '.join(POSTURES)}")


@dataclass(frozen=True)
class _Item:
    """One point set that must touch: a label, the kind of read-out and MuJoCo ids."""

    label: str
    kind: str  # "sites" (highest of these sites), "geoms" (lowest of these geoms), "end" (capsule's distal end)
    ids: tuple[int, ...]


class BodyParts:
    """The named parts and joint roles of one built model, from the skeleton's roles and tree."""

    def __init__(self, built: BuiltModel):
        self.built = built
        self.skeleton: Skeleton = built.skeleton

    def _parent(self, bone: Bone) -> Bone:
        return self.skeleton.bone(bone.parent)

    @cached_property
    def named(self) -> dict[str, Part]:
        """Returns the named parts (``skelevo.parts``: the same meaning as in a stage goal)."""
        return resolve_parts(self.skeleton)

    @cached_property
    def hands(self) -> tuple[Bone, ...]:
        """Returns the hands (the skeleton's role; a file without it: the leaves that are
        neither feet nor head)."""
        if not self.skeleton.hands:
            raise ConfigError(f"skeleton {self.skeleton.name!r}: no hands (leaves other than feet and head)")
        return tuple(self.skeleton.bone(h) for h in self.skeleton.hands)

    @cached_property
    def chest(self) -> Bone:
        """Returns the chest (``back``/``trunk``): the lowest common ancestor of the head and the hands."""
        return self.skeleton.bone(self.skeleton.trunk[-1])

    @cached_property
    def trunk(self) -> tuple[Bone, ...]:
        """Returns the trunk: the bones from the root up to the chest."""
        return tuple(self.skeleton.bone(b) for b in self.skeleton.trunk)

    def bones(self, role: str) -> tuple[Bone, ...]:
        """Returns the bones that carry the joints of a role (e.g. "hip": the thighs)."""
        names = set(self.joints[role])
        return tuple(b for b in self.skeleton.bones if b.joint is not None and b.joint.name in names)

    @cached_property
    def joints(self) -> dict[str, tuple[str, ...]]:
        """Returns the hinge joint names of each role: hip, knee, ankle, shoulder, elbow,
        wrist (one per side), spine (the trunk's, root to chest), neck (chest to head)."""
        sk = self.skeleton
        roles: dict[str, list[str]] = {r: [] for r in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist")}

        def chain(end: Bone, names: tuple[str, str, str]) -> None:
            bone = end
            for role in names:
                if bone.joint is None or bone.joint.type != "hinge":
                    raise ConfigError(f"skeleton {sk.name!r}: bone {bone.name!r} has no hinge joint for the {role}")
                roles[role].append(bone.joint.name)
                bone = self._parent(bone)

        for foot in sk.feet:
            chain(sk.bone(foot), ("ankle", "knee", "hip"))
        for hand in self.hands:
            chain(hand, ("wrist", "elbow", "shoulder"))
        trunk = [self.chest, *sk.backward_sequence(self.chest.name)]
        head_path = [sk.bone(sk.head), *sk.backward_sequence(sk.head)]
        hinge = lambda b: b.joint is not None and b.joint.type == "hinge"  # noqa: E731
        spine = [b.joint.name for b in reversed(trunk) if hinge(b)]
        neck = [b.joint.name for b in reversed(head_path) if hinge(b) and b not in trunk]
        return {**{k: tuple(v) for k, v in roles.items()}, "spine": tuple(spine), "neck": tuple(neck)}

    def items(self, part: str) -> tuple[_Item, ...]:
        """Returns what must touch the floor for a named part (one item per bone): as
        ``parts.PartReader.floor_gaps`` reads it, the highest of a foot's sole corners of
        the part, the bottom of a knee's or elbow's capsule end, or the lowest point of any
        other bone's geometry.

        Raises ConfigError naming ``start.contacts`` for an unknown part."""
        model = self.built.model
        if part not in self.named:
            raise ConfigError(f"start.contacts: unknown part {part!r}; parts are {', '.join(PARTS)}")
        named = self.named[part]
        out = []
        for bone in named.bones:
            label = f"{part}[{bone}]"
            if named.points == "soles":
                out.append(_Item(label, "sites", tuple(model.site(f"{bone}:sole{k}").id for k in named.corners)))
            elif named.points == "ends":
                try:
                    out.append(_Item(label, "end", (end_capsule(model, part, bone),)))
                except ConfigError as error:
                    raise ConfigError(f"start.contacts: {error}") from None
            else:
                body = model.body(bone).id
                out.append(_Item(label, "geoms", tuple(g for g in range(model.ngeom) if model.geom_bodyid[g] == body)))
        return tuple(out)

    def posture(self, name: str) -> PoseConfig:
        """Returns a posture template (``POSTURES``) as a pose of this body's joints.

        Raises ConfigError naming ``start.posture`` for an unknown name."""
        check_posture(name, "start.posture")
        template = POSTURES[name]
        joints: dict[str, list[float]] = {}
        for role, names in self.joints.items():  # "fixed", "bounds" and "root_pitch" are not roles
            if role in ("spine", "neck"):
                for joint, angle in zip(names, self.share(names, template.get(role, 0.0)), strict=True):
                    joints[joint] = [angle] + [0.0] * (len(self.joint(joint).dofs) - 1)
            else:
                for joint in names:
                    n = len(self.joint(joint).dofs)
                    joints[joint] = (list(template.get(role, [])) + [0.0] * n)[:n]
        return PoseConfig(root_pitch=template.get("root_pitch", 0.0), joints=joints)

    def completed(self, pose: PoseConfig) -> PoseConfig:
        """Returns a pose with every hinge joint of the body set (those it leaves out at 0),
        or raises ConfigError naming ``start.pose`` for an unknown joint or a wrong count."""
        joints = {}
        for joint in self.skeleton.joints:
            if joint.type == "hinge":
                angles = list(pose.joints.get(joint.name, [0.0] * len(joint.dofs)))
                if len(angles) != len(joint.dofs):
                    raise ConfigError(f"start.pose.joints.{joint.name}: expected {len(joint.dofs)} angles")
                joints[joint.name] = angles
        unknown = sorted(set(pose.joints) - set(joints))
        if unknown:
            raise ConfigError(f"start.pose.joints: unknown joint {unknown[0]!r}")
        return PoseConfig(root_pitch=pose.root_pitch, joints=joints)

    def joint(self, name: str) -> Joint:
        """Returns the joint of this name."""
        return next(j for j in self.skeleton.joints if j.name == name)

    def share(self, names: tuple[str, ...], total: float) -> list[float]:
        """Returns a total flexion shared over joints in proportion to their range that way."""
        side = 1 if total >= 0 else 0
        reach = [abs(self.joint(n).dofs[0].range_deg[side]) for n in names]
        return [total * r / sum(reach) if sum(reach) else 0.0 for r in reach]


def _lowest(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """Returns the lowest world point (3,) of geom g (box corner, sphere or capsule end), m."""
    pos, mat, size = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
    kind = model.geom_type[g]
    down = np.array([0.0, 0.0, -1.0])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return pos + size[0] * down
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        axis = mat[:, 2] * size[1]
        end = pos - axis if axis[2] >= 0 else pos + axis
        return end + size[0] * down
    corners = pos + (np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size) @ mat.T
    return corners[corners[:, 2].argmin()]


def _lowest_z(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> float:
    """Returns the lowest world z of the given geoms (boxes, spheres, capsules), m."""
    pos, mat, size = data.geom_xpos[geoms], data.geom_xmat[geoms].reshape(-1, 3, 3), model.geom_size[geoms]
    kind = model.geom_type[geoms]
    # Half-extent of each shape straight down: a box's corners reach |R_z| . size below its
    # centre, a capsule's end |R_zz| * half-length plus its radius, a sphere its radius.
    box = (np.abs(mat[:, 2, :]) * size).sum(axis=1)
    capsule = np.abs(mat[:, 2, 2]) * size[:, 1] + size[:, 0]
    reach = np.where(kind == mujoco.mjtGeom.mjGEOM_CAPSULE, capsule, size[:, 0])
    reach = np.where(kind == mujoco.mjtGeom.mjGEOM_BOX, box, reach)
    return float((pos[:, 2] - reach).min())


def _item_point(model: mujoco.MjModel, data: mujoco.MjData, item: _Item) -> np.ndarray:
    """Returns the point (3,) of an item that decides whether it is down: the highest of
    its sites (all must be down), the lowest of its geoms, or its capsule's distal end."""
    if item.kind == "sites":
        points = data.site_xpos[list(item.ids)]
        return points[points[:, 2].argmax()]
    if item.kind == "geoms":
        points = np.array([_lowest(model, data, g) for g in item.ids])
        return points[points[:, 2].argmin()]
    g = item.ids[0]
    return capsule_end(model, data, g) - np.array([0.0, 0.0, model.geom_size[g, 0]])


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def free_angles(parts: BodyParts) -> tuple:
    """Returns the angles a search moves: FREE_ANGLES, and ONE_SIDE_ANGLES for a body
    whose two legs are not mirror images (bone offsets differing by more than 0.1 mm)."""
    sk = parts.skeleton
    if len(sk.feet) != 2:
        return FREE_ANGLES
    legs = [[sk.bone(foot), *sk.backward_sequence(foot)] for foot in sk.feet]
    for left, right in zip(*legs, strict=False):
        if left is right:  # up to where the legs meet
            break
        mirrored = np.array(right.offset) * [1.0, -1.0, 1.0]
        if np.abs(np.array(left.offset) - mirrored).max() > 1e-4:
            return FREE_ANGLES + ONE_SIDE_ANGLES
    return FREE_ANGLES


def _inside(point: np.ndarray, polygon: np.ndarray) -> float:
    """Returns how far a point (2,) is inside the convex hull of points (k x 2), m
    (negative outside; for fewer than three points, minus the distance to them)."""
    pts = sorted({(float(x), float(y)) for x, y in polygon})
    if len(pts) >= 3:  # Andrew's monotone chain, counter-clockwise

        def half(points):
            out: list[tuple[float, float]] = []
            for p in points:
                while len(out) >= 2 and _cross(out[-2], out[-1], p) <= 0:
                    out.pop()
                out.append(p)
            return out[:-1]

        hull = np.array(half(pts) + half(pts[::-1]))
        if len(hull) >= 3:
            edges = np.roll(hull, -1, axis=0) - hull
            normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1)[:, None]
            return float(((point - hull) * normals).sum(axis=1).min())
        pts = [tuple(p) for p in hull]
    a = np.array(pts[0])
    b = np.array(pts[-1])
    t = np.clip(np.dot(point - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0.0, 1.0)
    return -float(np.linalg.norm(point - (a + t * (b - a))))


class _Search:
    """The kinematic objective of one body, posture and contacts, and the compass search."""

    def __init__(
        self,
        parts: BodyParts,
        template: PoseConfig,
        contacts: list[str],
        free: tuple,
        lean: float,
        margin: float,
        clearance: float,
        soft: float = 0.0,
        on_seat: tuple[str, ...] = (),
        limits: dict[tuple[str, int], tuple[float, float]] | None = None,
    ):
        self.parts = parts
        self.limits = limits or {}  # (joint, dof): degrees the search keeps the angle within, beside its range
        self.clearance = clearance
        self.free = free
        self.lean = lean
        self.behind = 0.0  # m, how far the centre of mass is behind the feet's centre in the last pose measured
        self.built = parts.built
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        self.template = template
        self.items = [item for part in contacts for item in parts.items(part)]
        # Parts on a seat bear weight (the support polygon) but need not reach the floor.
        self.seated = [item for part in on_seat for item in parts.items(part)]
        self.margin = margin
        self.evaluations = 0
        self._ranges = {j.name: [d.range_deg for d in j.dofs] for j in self.built.skeleton.joints if j.type == "hinge"}
        self._qpos0 = self.model.qpos0.copy()
        self._qpos0[:3] = 0.0
        self._soles = [s for s in range(self.model.nsite) if ":sole" in self.model.site(s).name]
        self._body_geoms = np.array([g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] != 0])
        self._pairs, self._allowed = self._overlap_pairs(soft)
        self._g1 = np.array([p[0] for p in self._pairs])
        self._g2 = np.array([p[1] for p in self._pairs])
        self._reach = self.model.geom_rbound[self._g1] + self.model.geom_rbound[self._g2]

    def _overlap_pairs(self, soft: float) -> tuple[list[tuple[int, int]], np.ndarray]:
        """Returns the geom pairs of bones not joined by one joint (``model.self_collision_pairs``,
        colliding and excluded alike), and each pair's allowed penetration (its overlap in the
        standing reference pose, plus the tolerance, plus ``soft`` m between a trunk bone and
        a thigh or shank: the belly and chest pressed on the legs), m."""
        model = self.model
        trunk = {model.body(b.name).id for b in self.parts.trunk}
        legs = {model.body(b.name).id for b in (*self.parts.bones("hip"), *self.parts.bones("knee"))}
        colliding, excluded = self_collision_pairs(model, self.parts.skeleton.trunk)
        pairs = sorted(colliding + excluded)
        self.data.qpos[:] = model.qpos0
        mujoco.mj_kinematics(model, self.data)
        standing = np.array([self._distance(g1, g2) for g1, g2 in pairs])
        bodies = [{model.geom_bodyid[g1], model.geom_bodyid[g2]} for g1, g2 in pairs]
        belly = np.array([bool(b & trunk) and bool(b & legs) for b in bodies])
        return pairs, np.maximum(-standing, 0.0) + OVERLAP_TOLERANCE + soft * belly

    def _distance(self, g1: int, g2: int, distmax: float = 0.05) -> float:
        return mujoco.mj_geomDistance(self.model, self.data, g1, g2, distmax, None)

    def overlap(self) -> float:
        """Returns the deepest penetration between two bones beyond what the pair allows
        (its standing overlap plus OVERLAP_TOLERANCE) in the current kinematics, m
        (negative: a gap to spare; -inf when no two bones come near)."""
        xpos = self.data.geom_xpos
        near = np.flatnonzero(np.linalg.norm(xpos[self._g1] - xpos[self._g2], axis=1) <= self._reach)
        worst = [-self._distance(self._g1[k], self._g2[k]) - self._allowed[k] for k in near]  # bounding spheres touch
        return max(worst, default=-np.inf)

    def pose(self, x: np.ndarray) -> PoseConfig:
        """Returns the template with the free angles' offsets x (degrees) added, clipped to the joint ranges."""
        parts, joints = self.parts, {k: list(v) for k, v in self.template.joints.items()}
        pitch = self.template.root_pitch
        for offset, free in zip(x, self.free, strict=True):
            if free == "root":
                pitch += offset
            elif free in ("spine", "neck"):
                for name, share in zip(parts.joints[free], parts.share(parts.joints[free], offset), strict=True):
                    joints[name][0] += share
            elif len(free) == 3:  # one side's joint only
                role, dof, side = free
                joints[parts.joints[role][side]][dof] += offset
            else:
                role, dof = free
                for name in parts.joints[role]:
                    joints[name][dof] += offset
        for name, angles in joints.items():
            for k, (lo, hi) in enumerate(self._ranges[name]):
                low, high = self.limits.get((name, k), (lo, hi))
                angles[k] = round(min(max(float(angles[k]), lo, low), hi, high), 2)
        # Built unvalidated: every angle is a float within its joint's range by construction.
        return PoseConfig.model_construct(root_pitch=round(float(pitch), 2), joints=joints)

    def measure(self, pose: PoseConfig) -> tuple[np.ndarray, float, float]:
        """Returns for a pose: each item's height above the body's lowest point (m), the
        overlap (m) and how far the centre of mass is inside the parts' support polygon (m).
        All three are the same wherever the pose stands, so the root stays at the origin."""
        model, data = self.model, self.data
        data.qpos[:] = self._qpos0
        for name, angles in pose.joints.items():
            data.qpos[self.built.hinge_qpos[name]] = np.radians(angles)
        half = math.radians(pose.root_pitch) / 2
        data.qpos[3:7] = [math.cos(half), 0.0, math.sin(half), 0.0]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        lowest = _lowest_z(model, data, self._body_geoms)
        points = np.array([_item_point(model, data, item) for item in self.items + self.seated])
        com = data.subtree_com[self.built.body_ids[0], :2]
        self.behind = float(data.site_xpos[self._soles, 0].mean() - com[0])
        return points[: len(self.items), 2] - lowest, self.overlap(), _inside(com, points[:, :2])

    def cost(self, x: np.ndarray) -> float:
        self.evaluations += 1
        heights, overlap, inside = self.measure(self.pose(x))
        scale = CONTACT_SCALE
        return float(
            ((heights / scale) ** 2).sum()
            + (max(overlap + self.clearance, 0.0) / OVERLAP_SCALE) ** 2
            + (max(self.margin - inside, 0.0) / scale) ** 2
            + REGULARISATION * np.abs(x).sum()
            + self.lean * max(self.behind, 0.0)
        )

    def run(self) -> np.ndarray:
        """Returns the free angles' offsets (degrees) found by a compass search from 0."""
        x = np.zeros(len(self.free))
        best = self.cost(x)
        step = START_STEP
        while step >= END_STEP:  # take the best of the 2 n moves; halve the step when none helps
            moves = [x + sign * step * np.eye(len(x))[k] for k, sign in itertools.product(range(len(x)), (1.0, -1.0))]
            values = [self.cost(m) for m in moves]
            k = int(np.argmin(values))
            if values[k] < best - 1e-12:
                x, best = moves[k], values[k]
            else:
                step /= 2
        return self._nelder_mead(x)

    def _nelder_mead(self, x: np.ndarray, step: float = 4.0, iterations: int = 400) -> np.ndarray:
        """Returns x polished by Nelder-Mead (the usual coefficients), which moves several
        angles at once where the compass's one-at-a-time steps stall (a part put down
        lifts another)."""
        simplex = [x] + [x + step * e for e in np.eye(len(x))]
        values = [self.cost(p) for p in simplex]
        for _ in range(iterations):
            order = np.argsort(values, kind="stable")
            simplex, values = [simplex[i] for i in order], [values[i] for i in order]
            if values[-1] - values[0] < 1e-9:
                break
            centre = np.mean(simplex[:-1], axis=0)
            reflected = centre + (centre - simplex[-1])
            fr = self.cost(reflected)
            if fr < values[0]:
                expanded = centre + 2 * (centre - simplex[-1])
                fe = self.cost(expanded)
                simplex[-1], values[-1] = (expanded, fe) if fe < fr else (reflected, fr)
            elif fr < values[-2]:
                simplex[-1], values[-1] = reflected, fr
            else:
                contracted = centre + 0.5 * (simplex[-1] - centre)
                fc = self.cost(contracted)
                if fc < values[-1]:
                    simplex[-1], values[-1] = contracted, fc
                else:  # shrink towards the best
                    simplex = [simplex[0]] + [simplex[0] + 0.5 * (p - simplex[0]) for p in simplex[1:]]
                    values = [values[0]] + [self.cost(p) for p in simplex[1:]]
        return simplex[int(np.argmin(values))]


def find_start_pose(
    built: BuiltModel,
    config: Config,
    posture: str | PoseConfig,
    contacts: list[str] | tuple[str, ...] | None = None,
    seat: bool = False,
) -> FoundPose:
    """Returns joint angles of ``posture`` (a ``POSTURES`` name, or a pose to start from
    whose joints left out are 0) that put every part of ``contacts`` (default: the
    posture's ``CONTACTS``) on the floor, overlap no bones and rest statically after
    settling; raises ConfigError naming ``start.contacts`` when none is found.

    ``built`` is the body's model (its tone from ``config.tone``); ``config`` gives
    ``physics.static_speed``, ``poses.settle_time`` and ``fitness.ground_tolerance``.
    ``seat``: the buttocks rest on a seat (``config.scene.seat``) put under them in the
    pose found, as ``model.seat_under_hips`` does; the contacts are on the floor, the
    centre of mass over them and the buttocks, and the pose settles on the seat (``built``
    may have the seat or not). Found once per process for the same body, physics,
    tone and request (the search is deterministic; a run builds its scene several times).
    """
    key = (
        built.skeleton,
        "seat" if seat else built.model.ngeom,  # a prop changes the scene; a seat is placed under the pose found
        config.physics.model_dump_json(),
        config.tone.model_dump_json(),
        config.poses.settle_time,
        config.fitness.ground_tolerance,
        posture if isinstance(posture, str) else posture.model_dump_json(),
        None if contacts is None else tuple(contacts),
        seat,
    )
    if key not in _FOUND:
        if len(_FOUND) >= 32:
            _FOUND.clear()
        _FOUND[key] = _search_start_pose(built, config, posture, contacts, seat)
    return _FOUND[key]


_FOUND: dict[tuple, FoundPose] = {}


def found_key_pose(built: BuiltModel, config: Config, pose: KeyPoseConfig) -> tuple[PoseConfig, dict | None]:
    """Returns a stage's key pose (``poses.standing`` of its config) as angles, and, when
    it names a posture, what was found for this body (``FoundPose.record()``; else None).

    The found pose puts ``pose.contacts`` down (default: the stage goal's contacts, else
    the posture's own) and rests there under the stage's tone, as a task's start does;
    ConfigError naming ``key_pose`` when the posture is unknown or cannot be put down."""
    if pose.posture is None:
        return pose, None
    check_posture(pose.posture, "key_pose.posture")
    goal = config.fitness.goal
    contacts = pose.contacts or (list(goal.contacts) if goal is not None and goal.contacts else None)
    try:
        found = find_start_pose(built, config, pose.posture, contacts)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("start.contacts:", "key_pose:", 1)) from None
    return PoseConfig(joints=found.pose.joints), found.record()


def _search_start_pose(built: BuiltModel, config: Config, posture, contacts, seat: bool) -> FoundPose:
    """``find_start_pose`` without its cache: the search itself."""
    if seat:
        if not config.scene.seat.enabled:
            raise ConfigError("start.seat: the scene has no seat; set scene.seat.enabled = true")
        built = build_model(built.skeleton, config.physics, config.tone)  # searched bare: the seat follows the pose
    if contacts is None:
        if not isinstance(posture, str) or posture not in CONTACTS:
            raise ConfigError("start.contacts: name the parts that rest on the floor")
        contacts = CONTACTS[posture]
    contacts = list(contacts)
    if not contacts:
        raise ConfigError("start.contacts: name at least one part that rests on the floor")
    parts = BodyParts(built)
    template = parts.posture(posture) if isinstance(posture, str) else parts.completed(posture)
    spec = POSTURES[posture] if isinstance(posture, str) else {}  # a given pose: none of a template's options
    fixed = spec.get("fixed", [])
    lean = LEAN_WEIGHT if spec.get("lean") else 0.0
    soft = spec.get("trunk_on_legs", 0.0)
    limits = {
        (name, dof): (template.joints[name][dof] - bound, template.joints[name][dof] + bound)
        for (role, dof), bound in spec.get("bounds", {}).items()
        for name in parts.joints[role]
    }
    free = tuple(f for f in free_angles(parts) if (f if isinstance(f, str) else f[:2]) not in fixed)
    for part in contacts:
        parts.items(part)  # unknown names fail before any search
    evaluations, failure = 0, ""
    # Legs that differ: the search over both sides' angles at once can stall where a
    # one-side move traded one part for another (the CMU rig lying supine: the left ankle
    # at its limit, the back 13 mm up), or find a pose that does not rest (lying prone at
    # 1.70 m: a hand sinks onto a thigh). When every attempt fails so, each is tried again
    # searching the shared angles first, as for a mirrored body (the legs' few centimetres
    # leave every part within about a millimetre), then every angle from there. Mirrored
    # legs, and poses the first way finds, are searched exactly as before.
    #
    # A head whose back lies behind the chest's (a slim body: the male of 1.90 m and 70 kg,
    # the head 4 mm behind the chest box) cannot let the back down lying supine with the
    # neck straight: the head props the chest 12 mm up. When every way above fails, the
    # search tries once more with the neck's flexion free (the chin a little tucked, as a
    # person lies); poses found before stay as they were.
    shared = tuple(f for f in free if isinstance(f, str) or len(f) == 2)
    ways = [(False, free)] + ([(True, free)] if shared != free else [])
    if parts.joints["neck"]:
        ways.append((False, (*free, "neck")))
    on_seat = ("buttocks",) if seat else ()
    for (shared_first, angles), (margin, clearance) in itertools.product(ways, ATTEMPTS):
        options = (lean, margin, clearance, soft, on_seat, limits)
        if shared_first:
            first = _Search(parts, template, contacts, shared, *options)
            search = _Search(parts, first.pose(first.run()), contacts, angles, *options)
            evaluations += first.evaluations
        else:
            search = _Search(parts, template, contacts, angles, *options)
        pose = search.pose(search.run())
        evaluations += search.evaluations
        heights, overlap, inside = search.measure(pose)
        if not _placed(heights, overlap, inside):
            worst = search.items[int(heights.argmax())].label
            failure = failure or (
                f"the closest pose leaves {worst} {heights.max():.3f} m up, overlaps bones by "
                f"{max(overlap + OVERLAP_TOLERANCE, 0):.3f} m, "
                f"centre of mass {-min(inside, 0):.3f} m outside the support"
            )
            continue
        if seat:  # settled on a seat under the buttocks of the pose, as make_scene puts it
            prop = seat_under_hips(built, pose_qpos(built, pose.joints, pose.root_pitch), config.scene.seat)
            on_it = build_model(built.skeleton, config.physics, config.tone, props=(prop,))
            found = _settle(_Search(BodyParts(on_it), template, contacts, angles, *options), pose, config)
        else:
            found = _settle(search, pose, config)
        if isinstance(found, str):
            failure = found
            continue
        settled_state, reached, settled_overlap = found
        return FoundPose(
            pose=pose,
            settled_state=settled_state,
            contacts_reached=reached,
            overlap=max(0.0, overlap + OVERLAP_TOLERANCE, settled_overlap + OVERLAP_TOLERANCE),
            evaluations=evaluations,
        )
    name = posture if isinstance(posture, str) else "the given pose"
    raise ConfigError(
        f"start.contacts: cannot put {', '.join(contacts)} down from {name} for skeleton "
        f"{built.skeleton.name!r}: {failure}"
    )


def _placed(heights: np.ndarray, overlap: float, inside: float) -> bool:
    """Returns whether a searched pose (``_Search.measure``) has every part down, no bones
    overlapping and the centre of mass over the support: worth settling in physics."""
    return heights.max() <= KINEMATIC_TOLERANCE and overlap <= OVERLAP_SLACK and inside >= 0


def _settle(search: _Search, pose: PoseConfig, config: Config) -> tuple[np.ndarray, dict[str, float], float] | str:
    """Returns (settled state, height per part after settling, overlap after settling as
    ``_Search.overlap``) if the pose rests where it was put, or a sentence saying why not."""
    model = search.model
    placed = pose_qpos(search.built, pose.joints, pose.root_pitch)
    # As initial_pose.make_initial_pose settles poses.seated (the same steps, so the same
    # state to the bit): placed at rest, the tone holding it, for poses.settle_time.
    data = mujoco.MjData(model)
    data.qpos[:] = placed
    data.ctrl[:] = placed[search.built.actuator_of_qpos]
    mujoco.mj_forward(model, data)
    for step in range(int(round(config.poses.settle_time / model.opt.timestep))):
        mujoco.mj_step(model, data)
        if step == 0:
            first = data.qpos[3:7].copy()
    if not np.isfinite(data.qpos).all():
        return "the pose diverged while settling"
    data.time = 0.0
    settled_state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, settled_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    rest = _at_rest(search, config, data, settled_state, first)
    return rest if isinstance(rest, str) else (settled_state, *rest)


def _at_rest(
    search: _Search,
    config: Config,
    data: mujoco.MjData,
    settled_state: np.ndarray,
    first_quat: np.ndarray,
    overlap_matters: bool = True,
) -> tuple[dict[str, float], float] | str:
    """Returns (height per part, overlap as ``_Search.overlap``) of a settled state (data,
    at settled_state, its ctrl the tone's targets) if it rests there, or a sentence saying
    why not: held by the tone for CHECK_TIME more, the root never moves as fast as
    physics.static_speed (unless the body sits on a seat, where it rocks in place) nor
    drifts (a slow topple starts slowly); no bones overlap; the
    trunk turned at most MAX_ROLL from first_quat (the root's orientation when the
    settling began); every part within fitness.ground_tolerance of the floor. data ends
    at settled_state. overlap_matters False: overlapping bones are measured, not refused."""
    model = search.model
    settled_root = data.qpos[:3].copy()
    speed = float(np.abs(data.qvel[:6]).max())  # the root's, m/s and rad/s
    for _ in range(int(round(CHECK_TIME / model.opt.timestep))):
        mujoco.mj_step(model, data)
        speed = max(speed, float(np.abs(data.qvel[:6]).max()))
    drift = float(np.linalg.norm(data.qpos[:3] - settled_root))
    mujoco.mj_setState(model, data, settled_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    roll = math.degrees(2 * math.acos(min(1.0, abs(float(np.dot(first_quat, data.qpos[3:7]))))))
    reached: dict[str, float] = {}
    for item in search.items:
        part = item.label.split("[")[0]
        height = max(0.0, float(_item_point(model, data, item)[2]))
        reached[part] = max(reached.get(part, 0.0), height)
    search.data.qpos[:] = data.qpos
    mujoco.mj_kinematics(model, search.data)
    overlap = search.overlap()
    tol = config.fitness.ground_tolerance
    lifted = {p: h for p, h in reached.items() if h > tol}
    # A body on a seat rocks in place on it (its capsules on the box: 0.05-0.08 rad/s, a few
    # mm): it rests when it neither drifts nor rolls. Every other pose must also be still.
    still = speed < config.physics.static_speed or bool(search.seated)
    if not still or drift > STILL_DRIFT:
        return (
            f"the pose does not rest (root speed up to {speed:.3f}, drift {drift:.3f} m "
            f"in {CHECK_TIME:g} s after settling)"
        )
    if overlap > OVERLAP_SLACK and overlap_matters:
        return f"bones overlap by {overlap + OVERLAP_TOLERANCE:.3f} m after settling"
    if roll > MAX_ROLL:
        return f"the body rolls {roll:.0f} degrees while settling"
    if lifted:
        part, h = max(lifted.items(), key=lambda kv: kv[1])
        return f"{part} lift {h:.3f} m off the floor while settling"
    return reached, overlap


def given_start_rests(
    built: BuiltModel,
    config: Config,
    posture: str,
    contacts: list[str] | tuple[str, ...] | None,
    settled_state: np.ndarray,
    ctrl: np.ndarray,
    first_qpos: np.ndarray,
) -> str | None:
    """Returns None when a task's given start (``poses.seated``, settled as
    ``initial_pose.make_initial_pose`` does: ``settled_state``, the tone at ``ctrl``, the
    settling begun at ``first_qpos``) passes what a found start must: ``contacts``
    (default: the posture's) down, no bones overlapping beyond the posture's allowance,
    at rest; else a sentence saying why not (the start is then found for the body).

    Overlapping bones do not reject a given start: the task's author chose it (the
    default crouch presses the chest 6.7 cm into the thighs, 1.2 cm more than a found
    crouch may), and ``skelevo.realism`` reports it; a pose that is not the body's shows
    as parts off the floor or a body that rolls away."""
    contacts = list(contacts) if contacts is not None else list(CONTACTS[posture])
    parts = BodyParts(built)
    search = _Search(
        parts,
        parts.posture(posture),
        contacts,
        free_angles(parts),
        0.0,
        0.0,
        0.0,
        POSTURES[posture].get("trunk_on_legs", 0.0),
    )
    data = mujoco.MjData(search.model)
    mujoco.mj_setState(search.model, data, settled_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    data.ctrl[:] = ctrl
    mujoco.mj_forward(search.model, data)
    rest = _at_rest(search, config, data, settled_state, first_qpos[3:7], overlap_matters=False)
    return rest if isinstance(rest, str) else None
