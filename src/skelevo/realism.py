"""How an animator would judge a rise: realism measures of one simulated motion.

Not in the paper. Each measure is computed from the states a skeleton passed through,
from the start state (time 0) until it settled, at the physics timestep:

- foot slide: per foot, the horizontal travel of the sole's centre while the foot is on
  the floor (its lowest sole corner within ``ON_FLOOR`` of it) in two consecutive steps;
  a foot that leaves the floor and is put down again makes a *step*, counted apart with
  the horizontal distance between lift-off and touch-down.
- overlap: the deepest interpenetration between the geoms of two bones that are not
  adjacent, over the motion (sampled every ``OVERLAP_EVERY`` steps). Bones with no joint
  (the clavicles on Spine3, the hip bones on Spine1) are rigid parts of their parent, so
  "adjacent" is a joint between two rigid groups (the pelvis box and the tops of the
  thighs). Pairs the box geometry cannot keep apart are excluded and listed in
  ``Realism.excluded_pairs``: those joined to the same rigid group (the belly box and the
  thighs) and those that already overlap in the standing reference pose (the hanging hands
  and the thighs); the same pairs ``physics.self_collision`` leaves out
  (``model.self_collision_pairs``).
- rise duration: from the first impulse to the first instant the centre of mass is within
  5 % of its final height.
- peak flexion of the hips and knees (the first dof of each joint, flexion positive, as the
  skeleton files define it) and of the trunk (the mid-hip to neck line against the
  vertical, forward positive), degrees.
- jitter: mean absolute second difference of the hinge angles, rad/s².
- tone work: the mechanical work of the joint drives, the integral of |torque × joint
  speed| over the motion, J, and per kilogram of body mass.
- help: the external impulse of the evolved forces as a multiple of body weight × 1 s.

Human figures to compare with are in docs/benchmarks.md ("Realism").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from skelevo.model import self_collision_pairs
from skelevo.simulation import ON_FLOOR, Scene

OVERLAP_EVERY = 5  # physics steps between overlap checks (20 ms at the default 4 ms)
RISEN = 0.05  # fraction of the final CoM height that counts as arrived

# Human figures to hold the measures against (../shared/reference/human-motion-norms.md).
HUMAN_FIGURES = {
    "rise_duration_s": "chair 1.6-1.8 s (Greve et al. 2013; Hayamizu et al. 2025); "
    "floor 4.1 +/- 1.1 s (Bohannon and Lusardi 2004)",
    "getup_duration_s": "floor to stand 4.1 +/- 1.1 s (Bohannon and Lusardi 2004)",
    "getup_still_s": "0: people rise without resting between postures",
    "foot_slide_m": "0: planted feet (foot skate is the artefact animators reject first)",
    "deepest_overlap_m": "0: a body does not pass through itself",
    "peak_trunk_flexion_deg": "chair: 34-37 (Greve et al. 2013)",
    "peak_hip_flexion_deg": "chair: 95.5 +/- 10 at seat-off (Hayamizu et al. 2025)",
    "peak_knee_flexion_deg": "chair: 88 seated (Hayamizu et al. 2025)",
    "impulse_bw": "0: no helper lifts a person",
}


@dataclass(frozen=True)
class Realism:
    """Realism measures of one motion; lengths in m, angles in degrees, times in s."""

    foot_slide_m: list[float]  # per foot (skeleton.feet order): travel on the floor
    steps: int  # foot lifts followed by a touch-down
    step_length_m: list[float]  # horizontal length of each step
    deepest_overlap_m: float  # deepest interpenetration of non-adjacent bones (0: none)
    overlap_bones: list[str]  # the two bones of that overlap ([] if none)
    rise_duration_s: float | None  # None: the CoM never came within 5 % of its final height
    peak_hip_flexion_deg: float
    peak_knee_flexion_deg: float
    peak_trunk_flexion_deg: float
    jitter_rad_s2: float
    tone_work_J: float
    tone_work_J_per_kg: float
    impulse_bw: float  # total external impulse / (body weight x 1 s)
    excluded_pairs: list[list[str]] = field(default_factory=list)

    def to_json(self) -> dict:
        """Returns the measures as a JSON-ready dict (floats rounded to 0.1 mm or 0.01)."""
        return {k: _rounded(v) for k, v in asdict(self).items()}


def _rounded(value):
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def overlap_pairs(scene: Scene) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Returns (checked, excluded) geom pairs: those of bones in different rigid groups not
    joined by a joint; excluded are those already interpenetrating when standing. The same
    pairs as the model's self-collision (``model.self_collision_pairs``): with
    ``physics.self_collision`` on, the checked pairs are the ones that collide."""
    return self_collision_pairs(scene.model, scene.built.skeleton.trunk)


def _flexion_dofs(scene: Scene) -> tuple[list[int], list[int]]:
    """Returns the qpos addresses of the hips' and the knees' flexion dofs: the first dof of
    the joint of each child of a hip bone, and of that child's child."""
    skeleton, built = scene.built.skeleton, scene.built
    hips, knees = [], []
    for hip in skeleton.hips:
        thigh = next(b for b in skeleton.bones if b.parent == hip)
        shank = next(b for b in skeleton.bones if b.parent == thigh.name)
        hips.append(built.hinge_qpos[thigh.joint.name][0])
        knees.append(built.hinge_qpos[shank.joint.name][0])
    return hips, knees


def measure(scene: Scene, states: np.ndarray, genome: np.ndarray) -> Realism:
    """Returns the realism measures of one motion.

    states: (nstep x nstate) mjSTATE_FULLPHYSICS rows from time 0 (the start state) until
    the skeleton settled, one per physics step. genome: (n_genes,) its impulses, N·s.
    """
    model, built, skeleton = scene.model, scene.built, scene.built.skeleton
    nq, nv, h = model.nq, model.nv, scene.timestep
    qpos, qvel = states[:, 1 : 1 + nq], states[:, 1 + nq : 1 + nq + nv]
    nstep = len(states)
    controls = scene.window_controls(np.atleast_2d(genome), min(nstep, scene.window_steps))[0, :, : model.nu]
    layout = built.sensors
    sole_sites = [model.site(f"{foot}:sole{k}").id for foot in skeleton.feet for k in range(4)]
    data = mujoco.MjData(model)
    soles = np.empty((nstep, len(sole_sites), 3))
    com = np.empty(nstep)
    trunk = np.empty(nstep)
    checked, excluded = overlap_pairs(scene)
    deepest, deepest_pair = 0.0, None
    fromto = np.zeros(6)
    root, neck = built.body_ids[0], model.body(skeleton.head).id
    for t in range(nstep):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        soles[t] = data.site_xpos[sole_sites]
        com[t] = data.subtree_com[root, 2]
        line = data.xpos[neck] - data.xpos[root]
        forward = data.xmat[root].reshape(3, 3)[:, 0]
        lean = line[:2] @ (forward[:2] / max(np.linalg.norm(forward[:2]), 1e-9))
        trunk[t] = math.degrees(math.atan2(lean, line[2]))
        if t % OVERLAP_EVERY == 0:
            for a, b in checked:
                d = mujoco.mj_geomDistance(model, data, a, b, 0.0, fromto)
                if d < -deepest:
                    deepest, deepest_pair = -d, (a, b)
    soles = soles.reshape(nstep, layout.n_feet, 4, 3)
    power = _tone_power(scene, qpos, qvel, controls)

    slide, steps, step_lengths = _foot_travel(soles)
    final = com[-1]
    first_impulse = scene.plan.first_step
    arrived = np.nonzero(np.abs(com[first_impulse:] - final) <= RISEN * final)[0]
    hips, knees = _flexion_dofs(scene)
    hinges = np.concatenate(list(built.hinge_qpos.values()))
    angles = qpos[:, hinges]
    jitter = float(np.abs(np.diff(angles, n=2, axis=0)).mean() / h**2) if nstep > 2 else 0.0
    work = float(power.sum() * h)
    weight = skeleton.mass * -model.opt.gravity[2]

    def bone(g: int) -> str:
        return model.body(model.geom_bodyid[g]).name

    return Realism(
        foot_slide_m=slide,
        steps=steps,
        step_length_m=step_lengths,
        deepest_overlap_m=deepest,
        overlap_bones=[bone(deepest_pair[0]), bone(deepest_pair[1])] if deepest_pair else [],
        rise_duration_s=float(arrived[0] * h) if len(arrived) else None,
        peak_hip_flexion_deg=math.degrees(float(qpos[:, hips].max())),
        peak_knee_flexion_deg=math.degrees(float(qpos[:, knees].max())),
        peak_trunk_flexion_deg=float(trunk.max()),
        jitter_rad_s2=jitter,
        tone_work_J=work,
        tone_work_J_per_kg=work / skeleton.mass,
        impulse_bw=float(scene.plan.external_impulse(genome)[0] / weight),
        excluded_pairs=sorted({tuple(sorted((bone(a), bone(b)))) for a, b in excluded}, key=str),
    )


def _tone_power(scene: Scene, qpos: np.ndarray, qvel: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Returns the joint drives' mechanical power |torque x joint speed| summed over the
    drives at every step, W (nstep,). The drives are position servos: torque =
    kp (target - q) - kv qdot, clamped to the joint's strength, as MuJoCo computes it."""
    model = scene.model
    targets = np.vstack([controls, np.tile(scene.standing_ctrl, (max(0, len(qpos) - len(controls)), 1))])
    q = qpos[:, scene.built.actuator_of_qpos]
    dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    speed = qvel[:, dof]
    gain, bias = model.actuator_gainprm, model.actuator_biasprm  # position servo: kp, [0, -kp, -kv]
    torque = gain[:, 0] * targets + bias[:, 1] * q + bias[:, 2] * speed
    torque = np.clip(torque, model.actuator_forcerange[:, 0], model.actuator_forcerange[:, 1])
    return np.abs(torque * speed).sum(axis=1)


def _foot_travel(soles: np.ndarray) -> tuple[list[float], int, list[float]]:
    """Returns each foot's travel on the floor, the number of steps and their lengths.

    soles: (nstep x n_feet x 4 x 3) sole corner positions, m."""
    centre = soles[..., :2].mean(axis=2)  # (nstep x n_feet x 2)
    down = soles[..., 2].min(axis=2) <= ON_FLOOR  # (nstep x n_feet)
    moved = np.linalg.norm(np.diff(centre, axis=0), axis=2)  # (nstep-1 x n_feet)
    slide = (moved * (down[1:] & down[:-1])).sum(axis=0)
    steps, lengths = 0, []
    for foot in range(down.shape[1]):
        lifted_at = None
        for t in range(1, len(down)):
            if down[t - 1, foot] and not down[t, foot]:
                lifted_at = t - 1
            elif lifted_at is not None and down[t, foot] and not down[t - 1, foot]:
                steps += 1
                lengths.append(float(np.linalg.norm(centre[t, foot] - centre[lifted_at, foot])))
                lifted_at = None
    return [float(s) for s in slide], steps, lengths


def measure_population(scene: Scene, genomes: np.ndarray, threads: int = 0) -> list[Realism | None]:
    """Returns the realism measures of each genome's motion (n x n_genes, N·s), simulated
    again in this process with its trajectory (about 0.1 s a genome on one core); None
    for a simulation that diverged."""
    from skelevo.evaluator import evaluate
    from skelevo.fitness import make_goal
    from skelevo.simulation import Simulator

    genomes = np.atleast_2d(genomes)
    with Simulator(scene, threads=threads) as simulator:
        _, outcome = evaluate(simulator, make_goal(scene), genomes, keep_trajectory=True)
    return [
        None if diverged else measure(scene, np.vstack([scene.seated_state, states]), genome)
        for states, genome, diverged in zip(outcome.trajectory, genomes, outcome.diverged, strict=True)
    ]


@dataclass(frozen=True)
class GetUp:
    """A staged run's whole get-up (every stage's best in sequence, each stage starting
    where the one before rested), timed as people's floor-to-stand is: times in s.

    The realism measures of ``Realism`` are the last stage's (its rise from the crouch);
    a person's floor-to-stand time (4.1 ± 1.1 s, Bohannon and Lusardi 2004) is the whole
    get-up, and so is this."""

    duration_s: float | None  # from the first drive (tone ramp or impulse) to the CoM within 5 % of its final height
    still_s: float  # of it, the time the body rested (every joint slower than physics.static_speed)
    stages_s: list[float]  # each stage's share of duration_s, in stage order

    def to_json(self) -> dict:
        return {k: _rounded(v) for k, v in asdict(self).items()}


def measure_getup(stages: list[tuple[Scene, np.ndarray, int]]) -> GetUp | None:
    """Returns the whole get-up of a staged run's best motion: stages holds, in order, each
    stage's scene, the genome (n_genes,) N·s of the best it handed over (the last stage's:
    its best) and how many of its motion's last rows come after its hand-over
    (``stages.handed_over``). Each is simulated again (one thread); None if one diverged."""
    from skelevo.simulation import Simulator

    com, still, stage_of = [], [], []
    for k, (scene, genome, rested) in enumerate(stages):
        with Simulator(scene, threads=1) as simulator:
            outcome = simulator.run(np.atleast_2d(genome), keep_trajectory=True)
        if outcome.diverged[0]:
            return None
        model = scene.model
        states = np.vstack([scene.seated_state, outcome.trajectory[0]])
        states = states[: len(states) - rested]
        if k:  # a stage's start is the step the one before ended at: counted once
            states = states[1:]
        data = mujoco.MjData(model)
        root = scene.built.body_ids[0]
        for row in states:
            data.qpos[:] = row[1 : 1 + model.nq]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            com.append(data.subtree_com[root, 2])
        speed = np.abs(states[:, 1 + model.nq : 1 + model.nq + model.nv]).max(axis=1)
        still += list(speed < scene.config.physics.static_speed)
        stage_of += [k] * len(states)
    com, still, stage_of = np.array(com), np.array(still), np.array(stage_of)
    first_scene = stages[0][0]
    # A person's get-up is timed from the first movement: here the first stage's tone ramp
    # or its first impulse, whichever drives the body first.
    h = first_scene.timestep
    first = min(first_scene.plan.first_step, int(round(first_scene.config.tone.ramp_start / h)))
    arrived = np.nonzero(np.abs(com[first:] - com[-1]) <= RISEN * com[-1])[0]
    if not len(arrived):
        return GetUp(None, float(still[first:].sum() * h), [])
    span = slice(first, first + int(arrived[0]))
    return GetUp(
        duration_s=float(arrived[0] * h),
        still_s=float(still[span].sum() * h),
        stages_s=[float((stage_of[span] == k).sum() * h) for k in range(len(stages))],
    )
