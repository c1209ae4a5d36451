"""The one place that turns a Skeleton (and a task's props) into a MuJoCo model (MjSpec -> MjModel).

Every bone is a body with explicit mass and inertia (de Leva, not geometry x density);
every hinge dof carries a position servo, the body's tone, whose torque is bounded by
the skeleton's strength. Bodies collide with the floor and the props (a seat), never with
other skeletons (each skeleton is simulated in its own MjData), and with each other only
if ``physics.self_collision`` is on: then every geom pair of ``self_collision_pairs`` is
a MuJoCo contact pair.

Sensors (read in the fitness function, one row per simulation step):
``com`` (3, whole-body centre of mass), ``hips`` (3 per hip bone), ``head`` (3),
``soles`` (3 per sole corner, 4 corners per foot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from skelevo.config import PhysicsConfig, SeatConfig, ToneConfig
from skelevo.errors import ConfigError
from skelevo.skeleton import Skeleton

FLOOR_GROUP = 1  # contype bit of the floor
BODY_GROUP = 2  # contype bit of the skeleton's geoms: collide with the floor only (bone on bone: explicit pairs)


@dataclass(frozen=True)
class SensorLayout:
    """Column slices of ``sensordata`` for each read-out, shapes in comments."""

    com: slice  # (3,)
    hips: slice  # (3 * n_hips,)
    head: slice  # (3,)
    soles: slice  # (3 * 4 * n_feet,)
    n_feet: int
    n_hips: int


@dataclass(frozen=True)
class BuiltModel:
    """A compiled model and the indices that link it back to the skeleton."""

    model: mujoco.MjModel
    skeleton: Skeleton
    body_ids: np.ndarray  # (n_bones,) MuJoCo body id of bone index i+1
    hinge_qpos: dict[str, list[int]]  # joint name -> qpos address of each dof
    actuator_of_qpos: np.ndarray  # (nu,) qpos address driven by each actuator
    sensors: SensorLayout
    standing_com_height: float  # metres, in the standing reference pose
    standing_hip_height: float  # metres, mean height of the hip joint centres when standing


def _quat_from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


@dataclass(frozen=True)
class Prop:
    """A box fixed in the world that the skeleton collides with (a seat), metres.

    pos: centre (3,). size: half sizes (3,). friction: sliding friction with the body.
    """

    name: str
    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    friction: float


def build_model(
    skeleton: Skeleton, physics: PhysicsConfig, tone: ToneConfig, props: tuple[Prop, ...] = ()
) -> BuiltModel:
    """Returns the compiled MuJoCo model of one skeleton on a floor, with any props."""
    spec = mujoco.MjSpec()
    spec.modelname = skeleton.name
    spec.compiler.degree = False
    spec.option.timestep = physics.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080

    floor = spec.worldbody.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0, 0, 0.05]
    floor.contype = FLOOR_GROUP
    floor.conaffinity = BODY_GROUP
    floor.friction = [physics.friction, 0.005, 0.0001]

    for prop in props:  # in the floor's collision group: the body touches it, nothing else does
        box = spec.worldbody.add_geom()
        box.name = prop.name
        box.type = mujoco.mjtGeom.mjGEOM_BOX
        box.pos = list(prop.pos)
        box.size = list(prop.size)
        box.contype = FLOOR_GROUP
        box.conaffinity = BODY_GROUP
        box.friction = [prop.friction, 0.005, 0.0001]
        box.rgba = [0.55, 0.4, 0.3, 1.0]

    bodies: dict[str, mujoco.MjsBody] = {}
    for bone in skeleton.bones:
        parent = spec.worldbody if bone.parent is None else bodies[bone.parent]
        body = parent.add_body()
        body.name = bone.name
        body.pos = list(bone.offset)
        body.mass = bone.mass
        body.ipos = list(bone.com)
        body.inertia = [bone.mass * r * r for r in bone.gyration]
        body.explicitinertial = True
        bodies[bone.name] = body
        joint = bone.joint
        if joint is not None and joint.type == "free":
            free = body.add_freejoint()
            free.name = joint.name
        elif joint is not None:
            for k, dof in enumerate(joint.dofs):
                hinge = body.add_joint()
                hinge.name = f"{joint.name}:{k}"
                hinge.type = mujoco.mjtJoint.mjJNT_HINGE
                hinge.axis = list(dof.axis)
                hinge.range = [math.radians(dof.range_deg[0]), math.radians(dof.range_deg[1])]
                hinge.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                hinge.armature = physics.armature
                hinge.damping = [0.5, 0.0, 0.0]
        for k, g in enumerate(bone.geoms):
            geom = body.add_geom()
            geom.name = f"{bone.name}:geom{k}"  # a name for the contact pairs; no effect on the physics
            geom.type = {
                "box": mujoco.mjtGeom.mjGEOM_BOX,
                "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
                "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
            }[g.type]
            geom.size = list(g.size) + [0.0] * (3 - len(g.size))
            if g.fromto is not None:
                geom.fromto = list(g.fromto)
            else:
                geom.pos = list(g.pos)
            geom.contype = BODY_GROUP
            geom.conaffinity = FLOOR_GROUP
            geom.friction = [physics.friction, 0.005, 0.0001]
            geom.mass = 0.0  # mass comes from the explicit inertial above
            geom.density = 0.0

    # Sites for the fitness read-outs: sole corners of each foot box, the hip joint
    # centres (origin of each hip's child bone) and the head's centroid.
    for foot in skeleton.feet:
        box = next(g for g in skeleton.bone(foot).geoms if g.type == "box")
        for k, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
            site = bodies[foot].add_site()
            site.name = f"{foot}:sole{k}"
            site.pos = [box.pos[0] + sx * box.size[0], box.pos[1] + sy * box.size[1], box.pos[2] - box.size[2]]
    for hip in skeleton.hips:
        site = bodies[hip].add_site()
        site.name = f"{hip}:centre"
    head_geom = skeleton.bone(skeleton.head).geoms[0]
    site = bodies[skeleton.head].add_site()
    site.name = f"{skeleton.head}:centroid"
    site.pos = list(head_geom.pos)

    def add_sensor(kind: mujoco.mjtSensor, obj_type: mujoco.mjtObj, name: str) -> None:
        sensor = spec.add_sensor()
        sensor.type = kind
        sensor.objtype = obj_type
        sensor.objname = name

    add_sensor(mujoco.mjtSensor.mjSENS_SUBTREECOM, mujoco.mjtObj.mjOBJ_BODY, skeleton.bones[0].name)
    for hip in skeleton.hips:
        add_sensor(mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_SITE, f"{hip}:centre")
    add_sensor(mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_SITE, f"{skeleton.head}:centroid")
    for foot in skeleton.feet:
        for k in range(4):
            add_sensor(mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_SITE, f"{foot}:sole{k}")

    for bone in skeleton.bones:
        if bone.joint is None or bone.joint.type == "free":
            continue
        for k, dof in enumerate(bone.joint.dofs):
            act = spec.add_actuator()
            act.name = f"{bone.joint.name}:{k}"
            act.target = f"{bone.joint.name}:{k}"
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            kp = dof.kp * tone.stiffness_scale
            act.set_to_position(kp=kp, kv=tone.damping * kp)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-dof.strength[0], dof.strength[1]]

    model = spec.compile()
    if physics.self_collision:  # the pairs depend on the standing pose, so on the compiled model
        for g1, g2 in self_collision_pairs(model, skeleton.trunk)[0]:
            pair = spec.add_pair()
            pair.geomname1, pair.geomname2 = model.geom(g1).name, model.geom(g2).name
            pair.condim = 3
            pair.friction = [physics.friction, physics.friction, 0.005, 0.0001, 0.0001]
        model = spec.compile()

    hinge_qpos: dict[str, list[int]] = {}
    for joint in skeleton.joints:
        if joint.type == "hinge":
            hinge_qpos[joint.name] = [
                int(model.jnt_qposadr[model.joint(f"{joint.name}:{k}").id]) for k in range(len(joint.dofs))
            ]
    actuator_of_qpos = np.array([model.jnt_qposadr[model.actuator_trnid[a, 0]] for a in range(model.nu)])
    n_feet, n_hips = len(skeleton.feet), len(skeleton.hips)
    sensors = SensorLayout(
        com=slice(0, 3),
        hips=slice(3, 3 + 3 * n_hips),
        head=slice(3 + 3 * n_hips, 6 + 3 * n_hips),
        soles=slice(6 + 3 * n_hips, 6 + 3 * n_hips + 12 * n_feet),
        n_feet=n_feet,
        n_hips=n_hips,
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    built = BuiltModel(
        model=model,
        skeleton=skeleton,
        body_ids=np.array([model.body(b.name).id for b in skeleton.bones]),
        hinge_qpos=hinge_qpos,
        actuator_of_qpos=actuator_of_qpos,
        sensors=sensors,
        standing_com_height=float(data.subtree_com[model.body(skeleton.bones[0].name).id, 2]),
        standing_hip_height=float(data.sensordata[sensors.hips].reshape(-1, 3)[:, 2].mean()),
    )
    return built


def pose_qpos(built: BuiltModel, joints: dict[str, list[float]], root_pitch_deg: float = 0.0) -> np.ndarray:
    """Returns qpos for a pose: hinge angles in degrees per joint, the root pitched forward
    by root_pitch_deg about the lateral axis, lifted so that its lowest point touches the
    floor and shifted so that the feet's centre is at x = y = 0. Shape (nq,)."""
    return PosePlacer(built)(joints, root_pitch_deg)


class PosePlacer:
    """``pose_qpos`` for many poses of one model (a scripted motion's frames): the model's
    bones and soles looked up once, one MjData; the same arithmetic, so the same qpos."""

    def __init__(self, built: BuiltModel):
        model = self.model = built.model
        self.built, self.data = built, mujoco.MjData(model)
        self.bone_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
        self.sole_sites = [s for s in range(model.nsite) if ":sole" in model.site(s).name]

    def __call__(self, joints: dict[str, list[float]], root_pitch_deg: float = 0.0) -> np.ndarray:
        model, data = self.model, self.data
        qpos = model.qpos0.copy()
        for name, angles in joints.items():
            for adr, angle in zip(self.built.hinge_qpos[name], angles, strict=True):
                qpos[adr] = math.radians(angle)
        qpos[3:7] = _quat_from_axis_angle([0, 1, 0], math.radians(root_pitch_deg))
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        lowest = min(lowest_point(model, data, g) for g in self.bone_geoms)
        soles = data.site_xpos[self.sole_sites]
        qpos[0] -= soles[:, 0].mean()
        qpos[1] -= soles[:, 1].mean()
        qpos[2] -= lowest
        return qpos


def seat_under_hips(built: BuiltModel, qpos: np.ndarray, seat: SeatConfig) -> Prop:
    """Returns a seat box standing on the floor whose top touches the lowest point of the
    skeleton's hip bones in the pose ``qpos`` (nq,), its front edge ``seat.front`` m ahead
    of the hip joints, centred on them side to side."""
    model = built.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    hip_ids = {model.body(name).id for name in built.skeleton.hips}
    top = min(lowest_point(model, data, g) for g in range(model.ngeom) if model.geom_bodyid[g] in hip_ids)
    if top <= 0.05:
        raise ConfigError(f"scene.seat: the hips of the start pose are {top:.3f} m above the floor; no room for a seat")
    centre = np.mean([data.xpos[i] for i in hip_ids], axis=0)
    front = centre[0] + seat.front
    return Prop(
        name="seat",
        pos=(front - seat.depth / 2, centre[1], top / 2),
        size=(seat.depth / 2, seat.width / 2, top / 2),
        friction=seat.friction,
    )


def lowest_point(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> float:
    """Returns the lowest world z of geom g (box corners, sphere or capsule ends), m."""
    pos, mat, size = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return pos[2] - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return pos[2] - abs(mat[2, 2]) * size[1] - size[0]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size
    return float((pos + corners @ mat.T)[:, 2].min())


def self_collision_pairs(
    model: mujoco.MjModel, trunk: tuple[str, ...]
) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Returns (colliding, excluded) geom pairs (geom ids, ascending) of the bones that can
    press into each other, derived from the skeleton's tree and its standing pose alone.

    A bone without a joint (a clavicle on the chest, a hip bone on the pelvis) moves with
    its parent: one rigid group (MuJoCo's ``body_weldid``). Left out altogether are the
    geoms of one group and of two groups joined by one joint (MuJoCo's own rule for bodies
    it never lets collide): their shapes meet at the joint by construction (the pelvis box
    and the thigh capsules at the hip, the upper arm and the chest at the shoulder). Left
    out too are the pairs of the trunk's bones (``trunk``: ``Skeleton.trunk``'s names, root
    to chest): between the pelvis and the chest lies the belly, which a bending person
    folds, while their boxes are rigid. A rig with a short belly segment (the CMU BVH's
    11 cm) has its chest box in its pelvis box by 1.9 cm at the chair's 80 degrees of
    spine flexion, and the shipped bodies' stay 3 cm apart there; with the pair colliding
    the rig's chair start could lean its trunk only 59 degrees and it never rose (0 of
    3 seeds; 8 of 10 without: docs/benchmarks.md, "Your character").
    Every other pair of bones is a candidate; excluded of them, and listed by the realism
    measure, are

    - the pairs of two groups joined to the same group (siblings: the belly box and both
      thighs on the pelvis, the head and both upper arms on the chest, the two thighs):
      their joints sit on one rigid box, so their shapes meet at its corners as the joints
      flex (the belly box's lower front edge reaches the tops of the thighs at 105 degrees
      of hip flexion, where a person's belly and groin give; with it the found floor-sit
      cannot crouch: 0 of 50 random vectors reach the crouch, 8 of 50 without it);
    - the pairs that interpenetrate in the standing reference pose (``qpos0``): the boxes
      and capsules of a standing body cannot avoid them (on the shipped bodies the hanging
      hands and forearms against the thighs and hip bones), and a contact there would push
      the arms out of the pose every task ends in.

    ``realism.overlap_pairs`` measures the colliding pairs and lists the excluded ones;
    ``start_pose`` allows every candidate pair its standing overlap.
    """
    weld, parent = model.body_weldid, model.body_parentid
    trunk_groups = {weld[model.body(name).id] for name in trunk}
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # qpos0: the standing reference pose
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    colliding, excluded = [], []
    for i, a in enumerate(geoms):
        for b in geoms[i + 1 :]:
            wa, wb = weld[model.geom_bodyid[a]], weld[model.geom_bodyid[b]]
            if wa == wb or weld[parent[wa]] == wb or weld[parent[wb]] == wa or {wa, wb} <= trunk_groups:
                continue
            siblings = weld[parent[wa]] == weld[parent[wb]]
            standing = mujoco.mj_geomDistance(model, data, a, b, 0.05, None)
            (excluded if siblings or standing < 0 else colliding).append((a, b))
    return colliding, excluded
