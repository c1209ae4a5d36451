"""Typed, validated experiment configuration (TOML, with units).

The default experiment ships as ``data/default.toml``; a user's file may set only some
keys and the rest keep their defaults. Every problem is raised as one ``ConfigError``
line naming the file and the key. Code below this edge trusts the values.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import tomli_w
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from skelevo.errors import ConfigError
from skelevo.skeleton import load_skeleton
from skelevo.tasks import load_task, skeleton_key, task_overrides

OptimizerName = Literal["paper", "cma", "random"]  # skelevo.optimizers.OPTIMIZERS


def _int_as_float(value: Any) -> Any:
    # Strict types, except that a TOML integer is a fine float ("10" is not, nor true).
    # Non-finite numbers are refused first, so that nan is not reported as "not > 0".
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"expected a finite number, found {value}")
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def _array_as_tuple(value: Any) -> Any:
    if isinstance(value, list):
        if len(value) != 2:
            raise ValueError(f"expected [min, max] (two numbers), found {len(value)}")
        return tuple(value)
    return value


PositiveFloat = Annotated[float, BeforeValidator(_int_as_float), Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, BeforeValidator(_int_as_float), Field(ge=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, BeforeValidator(_int_as_float), Field(allow_inf_nan=False)]
Interval = Annotated[tuple[FiniteFloat, FiniteFloat], BeforeValidator(_array_as_tuple)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Box(_Section):
    """A floor footprint, metres, relative to the centre of the feet in the seated start
    pose: x forward, y to the left. Its height band, if any, is set separately."""

    x: Interval
    y: Interval

    @field_validator("x", "y")
    @classmethod
    def _ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not v[0] < v[1]:
            raise ValueError(f"expected [min, max] with min < max (a box of some size), found [{v[0]}, {v[1]}]")
        return v


PartName = Literal["feet", "heels", "toes", "hips", "buttocks", "head", "hands", "knees", "elbows", "trunk", "back"]
PARTS: tuple[str, ...] = get_args(PartName)
"""Body parts a stage goal or a start may name (resolved per skeleton by skelevo.parts)."""
Z_REACH = 1.0
"""No part's point reaches above this multiple of stature (hips: of the standing hip height)."""


class Region(_Section):
    """Where a part must be at the end of a stage; an axis left out is unbounded. x, y: m
    relative to the centre of the feet in the stage's start state; z: a multiple of the
    body's stature (for ``hips``: of its standing hip height, as B2)."""

    x: Interval | None = None
    y: Interval | None = None
    z: Interval | None = None

    @field_validator("x", "y", "z")
    @classmethod
    def _ordered(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not v[0] < v[1]:
            raise ValueError(
                f"expected [min, max] with min < max (an empty region is never reached), found [{v[0]}, {v[1]}]"
            )
        return v


class GoalConfig(_Section):
    """A stage's goal, generalising B1-B3: a region per named part and the parts that
    must rest on the floor (every bone of the part within ``fitness.ground_tolerance``; a
    foot with all its sole corners, so that it is flat)."""

    feet: Region | None = None
    heels: Region | None = None
    toes: Region | None = None
    hips: Region | None = None
    buttocks: Region | None = None
    head: Region | None = None
    hands: Region | None = None
    knees: Region | None = None
    elbows: Region | None = None
    trunk: Region | None = None
    back: Region | None = None
    contacts: list[PartName] = Field(default_factory=list)

    def regions(self) -> dict[str, Region]:
        """Returns part name -> region of the parts this goal places."""
        return {name: r for name in PARTS if (r := getattr(self, name)) is not None}

    @model_validator(mode="after")
    def _reachable(self) -> GoalConfig:
        if not self.regions() and not self.contacts:
            raise ValueError("goal: names no region and no contact (leave the goal out for the paper's B1-B3)")
        for name, region in self.regions().items():
            if region.z is not None and region.z[0] > Z_REACH:
                unit = "standing hip height" if name == "hips" else "stature"
                raise ValueError(
                    f"goal.{name}.z: [{region.z[0]:g}, {region.z[1]:g}] x {unit} "
                    f"is above what any body reaches ({Z_REACH:g})"
                )
            if region.z is not None and region.z[1] <= 0:
                raise ValueError(f"goal.{name}.z: [{region.z[0]:g}, {region.z[1]:g}] is below the floor")
        if len(set(self.contacts)) != len(self.contacts):
            raise ValueError("goal.contacts: a part is listed twice")
        return self


class PhysicsConfig(_Section):
    timestep: Annotated[float, BeforeValidator(_int_as_float), Field(ge=1e-4, le=0.02, allow_inf_nan=False)] = 0.004
    """Physics timestep, s (0.1 ms to 20 ms)."""
    friction: PositiveFloat = 1.0
    """Sliding friction coefficient between body and floor."""
    armature: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.01
    """Rotor inertia added to every hinge, kg·m² (MuJoCo's joint armature)."""
    static_speed: PositiveFloat = 0.05
    """A skeleton is static while every joint speed (rad/s) and root speed (m/s) is below this."""
    static_time: PositiveFloat = 5.0
    """How long a skeleton must stay static to count as settled, s (paper: 5 s)."""
    max_time: PositiveFloat = 20.0
    """Cap on simulated time per evaluation, s; a skeleton not settled by then does not stand."""
    chunk_time: PositiveFloat = 1.0
    """Simulated time per batched native call between settling checks, s. Part of the
    simulation's definition: the solver restarts cold at every chunk (so a genome's motion
    never depends on its batch or thread), so another chunk_time gives other numbers."""
    self_collision: bool = False
    """If true, the bones collide with each other, not only with the floor and props:
    every pair of bones not joined by a joint, except those a box-and-capsule body cannot
    keep apart (``model.self_collision_pairs``). On in the tasks floor-sit (the default),
    supine, prone and chair; off in the defaults file and so in the crouch, whose hand-set
    start presses the chest into the thighs: its figures hold to the bit (docs/method.md,
    "Solid bodies")."""


class ToneConfig(_Section):
    """The body's joint drives: position servos bounded by the skeleton's strength."""

    stiffness_scale: PositiveFloat = 1.0
    """Multiplies every dof's kp from the skeleton file."""
    damping: NonNegativeFloat = 0.3
    """Derivative gain as a multiple of kp, s (kv = damping * kp)."""
    ramp_start: NonNegativeFloat = 0.0
    """When the drives' target starts to move from the seated to the standing pose, s."""
    ramp_time: NonNegativeFloat = 1.0
    """The target moves linearly from the seated to the standing pose over this, s."""
    via_time: NonNegativeFloat = 0.0
    """If > 0, the target first moves from the start pose to ``poses.via`` over this, s,
    and then over ``ramp_time`` to standing (a rise in two phases, e.g. from lying)."""


class ForcesConfig(_Section):
    """Eq. (1): a burst of chi vertical impulses on each active bone."""

    active_bones: list[int | str] | Literal["auto"] = Field(
        default_factory=lambda: [1, 2, 3, 4, 5, 6, 7, 12, 13, 14, 15]
    )
    """Active bones A_B, by 1-based index or name (paper: [1..7] u [12..15]), or "auto":
    chosen by a sensitivity screen before evolution (skelevo.bone_screen)."""
    auto_keep: Annotated[int, Field(ge=1, le=1000)] = 11
    """With active_bones = "auto": how many bones the screen keeps (the paper's hand-chosen set has 11)."""
    screen_vectors: Annotated[int, Field(ge=10, le=100_000)] = 100
    """With active_bones = "auto": random vectors over every bone the screen evaluates."""
    chi: Annotated[int, Field(ge=1, le=1000)] = 20
    """Impulses per bone in the burst."""
    dt: PositiveFloat = 0.05
    """Time between impulses, s."""
    tau: NonNegativeFloat = 0.0
    """Start time of the burst, s; impulse k is applied at tau + k*dt."""
    interval: Interval = (0.5, 3.75)
    """Default feasible interval [alpha, beta] for each impulse, N·s."""
    intervals: dict[str, Interval] = Field(default_factory=lambda: {f"Spine{k}": (0.0, 5.0) for k in (1, 2, 3)})
    """Per-bone overrides of the interval, keyed by bone name, N·s; entries for bones that
    are not active are ignored."""
    reference_mass: PositiveFloat = 73.0
    """The intervals are for a body of this mass, kg; for a skeleton of another mass m they
    are scaled by m / reference_mass. An impulse per kilogram is a change of velocity, so
    every body then gets the same velocities from the same genes (73 kg: the default
    skeleton, whose intervals are as written)."""
    extra_bursts: list[NonNegativeFloat] = Field(default_factory=list)
    """Start times of further bursts, s: each is chi impulses dt apart like the first and
    has its own impulse per active bone, so the genome grows by one gene per active bone
    per burst (a rise in two phases)."""
    burst_scales: list[PositiveFloat] = Field(default_factory=list)
    """Multiplies the intervals of each burst, the first and then the extra ones (empty:
    1 for all), so that one phase of a rise can push harder than another."""
    spread: bool = False
    """False (the paper): each of a burst's chi impulses acts in the one physics step of its
    instant. True: the burst acts as one constant force over [its start, its start + chi *
    dt) with the same total impulse, so the body is lifted steadily rather than kicked every
    dt (the kicks unload the feet, which then slide, and shake the joints)."""
    torques: dict[str, Interval] = Field(default_factory=dict)
    """Joint-torque bursts (not in the paper): one gene per entry and burst, the peak torque
    in N·m added to a hinge's drive over the burst's span [its start, its start + chi * dt)
    as a half sine, the drive's whole torque still limited to the joint's strength. Keyed
    by a hinge ("R-Knee:0") or by a joint without its side ("Knee:0"), whose gene then
    drives both sides alike. The sign is the hinge's own (flexion +, so extension is
    negative); scaled by mass / reference_mass like the impulses. The external impulse
    (help) counts the impulses only: these torques are the body's own. In a genome (and
    result.json's forces_Ns, where they are N·m) these genes follow the impulses', in
    this table's order."""
    propagation: Literal["bone", "descendants"] = "descendants"
    """'bone': each impulse acts at the bone's centre of mass. 'descendants': it is shared
    over the bone and its forward sequence in proportion to mass (the paper's reading that
    a force on a bone affects its forward sequence and not its backward one)."""

    @field_validator("active_bones")
    @classmethod
    def _not_empty(cls, v: list) -> list:
        if not v:
            raise ValueError("must name at least one bone")
        return v

    @model_validator(mode="after")
    def _one_scale_per_burst(self) -> ForcesConfig:
        if self.burst_scales and len(self.burst_scales) != 1 + len(self.extra_bursts):
            n = 1 + len(self.extra_bursts)
            raise ValueError(f"burst_scales: one per burst ({n}) or none, found {len(self.burst_scales)}")
        return self

    @field_validator("interval")
    @classmethod
    def _interval_ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _feasible(v)

    @field_validator("intervals")
    @classmethod
    def _intervals_ordered(cls, v: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        return _each_interval(v, _feasible)

    @field_validator("torques")
    @classmethod
    def _torques_ordered(cls, v: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        return _each_interval(v, _ordered)  # a torque may turn either way: ordered, of any sign


def _each_interval(v: dict[str, tuple[float, float]], check) -> dict[str, tuple[float, float]]:
    """Returns v after check(interval) on each entry; its error names the entry's key."""
    for key, interval in v.items():
        try:
            check(interval)
        except ValueError as exc:
            raise ValueError(f"{key}: {exc}") from None
    return v


def _ordered(v: tuple[float, float]) -> tuple[float, float]:
    lo, hi = v
    if lo > hi:
        raise ValueError(f"expected [alpha, beta] with alpha <= beta, found [{lo}, {hi}]")
    return v


def _feasible(v: tuple[float, float]) -> tuple[float, float]:
    lo, _ = _ordered(v)
    if lo < 0:
        raise ValueError(f"impulses are upwards (Eq. 1), so expected alpha >= 0, found {lo}")
    return v


class FitnessConfig(_Section):
    """Eqs. (2)-(4) and the plausibility limits of a rise."""

    feet_box: Box = Box(x=(-0.50, 0.30), y=(-0.25, 0.25))
    """B1, the area on the floor for the feet, m."""
    hips_box: Box = Box(x=(-0.55, 0.25), y=(-0.15, 0.15))
    """B2's footprint, the volume for the hip centroid, m."""
    hips_height: Interval = (0.909, 1.07)
    """B2's height band, in multiples of the body's standing hip height (its leg length:
    0.935 m for the default body, so 0.85-1.00 m)."""
    head_box: Box = Box(x=(-0.60, 0.35), y=(-0.20, 0.20))
    """B3's footprint, the volume for the head centroid, m."""
    head_height: Interval = (0.886, 1.029)
    """B3's height band, in multiples of stature (1.75 m for the default body: 1.55-1.80 m)."""
    ground_tolerance: PositiveFloat = 0.02
    """A sole point this close to the floor counts as on it, m."""
    max_foot_lift: PositiveFloat = 0.10
    """Neither foot may leave the floor by more than this during the motion, m."""
    max_com_rise: PositiveFloat = 0.05
    """The centre of mass may never go more than this above its final standing height, m."""

    @field_validator("hips_height", "head_height")
    @classmethod
    def _band_ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0 < v[0] < v[1]:
            raise ValueError(f"expected [min, max] with 0 < min < max, found [{v[0]}, {v[1]}]")
        return v

    violation_weight: PositiveFloat = 1.0
    """Fitness added per metre of violation of the two limits above."""
    unsettled_penalty: NonNegativeFloat = 1.0
    """Fitness added when the skeleton never settled, dimensionless."""
    goal: GoalConfig | None = None
    """A stage's goal (set from ``[stages.goal]``); None: the paper's B1-B3 above."""


class PoseConfig(_Section):
    """A pose: hinge angles per joint (degrees, one per dof) and the root's pitch."""

    root_pitch: FiniteFloat = 0.0
    """Rotation of bone 1 about the lateral axis, degrees; positive leans forward."""
    joints: dict[str, list[FiniteFloat]] = Field(default_factory=dict)
    """Joint name -> angle of each of its dofs, degrees; joints not named stay at 0."""


class KeyPoseConfig(PoseConfig):
    """A stage's key pose (the tone's target): angles as a pose, or a posture found for
    the body given (``skelevo.start_pose``, as a task's start), so that no angle is set
    by hand for one body."""

    posture: str | None = None
    """A start_pose.POSTURES name: the key pose is the angles that put ``contacts`` down
    from that posture and rest there, found for the body (then no joints are given)."""
    contacts: list[PartName] | None = None
    """With posture: the parts down in the found pose; left out: the stage goal's
    contacts, else the posture's own."""

    @model_validator(mode="after")
    def _posture_or_joints(self) -> KeyPoseConfig:
        if self.posture is not None and (self.joints or self.root_pitch):
            raise ValueError("give a posture (found for the body) or joint angles, not both")
        if self.contacts is not None and self.posture is None:
            raise ValueError("contacts are for a posture found for the body: give a posture")
        if self.contacts is not None and not self.contacts:
            raise ValueError("expected at least one part (leave the key out for the stage goal's contacts)")
        return self


class PosesConfig(_Section):
    """§IV: the skeletons start lying, move to seated by a scripted motion, and the tone
    then pulls toward standing. ``seated`` is the start pose of every evaluation, whatever
    the task calls it (on the floor, on a seat, or lying)."""

    lying: PoseConfig = PoseConfig(root_pitch=-90.0)
    seated: PoseConfig = PoseConfig(
        root_pitch=-10.0,
        joints={
            **{f"{side}-Hip": [120.0, 0.0, 0.0] for side in "LR"},
            **{f"{side}-Knee": [135.0] for side in "LR"},
            **{f"{side}-Ankle": [5.0, 0.0] for side in "LR"},
            "Spine2": [50.0, 0.0, 0.0],
            "Spine3": [30.0, 0.0, 0.0],
            **{f"{side}-Shoulder": [30.0, 10.0, 0.0] for side in "LR"},
            **{f"{side}-Elbow": [30.0] for side in "LR"},
        },
    )
    """A deep floor sit leaning back on the hands (the shipped default; see docs/method.md)."""
    standing: KeyPoseConfig = KeyPoseConfig()
    via: PoseConfig = PoseConfig()
    """The tone's intermediate target when ``tone.via_time`` > 0."""
    reach: Literal["script", "placed"] = "script"
    """How the start pose is reached: 'script', the scripted motion from lying (the
    paper's pre-processing); 'placed', put there directly (a seat is in the way of the
    script, or the start is lying)."""
    script_time: PositiveFloat = 2.0
    """Duration of the scripted lying-to-seated motion, s (kinematic, identical for all)."""
    settle_time: PositiveFloat = 2.0
    """Physics time the seated pose settles under the tone before evolution starts, s."""


class SeatConfig(_Section):
    """A seat box standing on the floor under the hips of the start pose. Its top touches
    the lowest point of the skeleton's hip bones in that pose, so it holds any body."""

    enabled: bool = False
    depth: PositiveFloat = 0.40
    """Front to back, m."""
    width: PositiveFloat = 0.50
    """Side to side, centred on the hips, m."""
    front: FiniteFloat = 0.10
    """Its front edge's distance forward of the hip joints in the start pose, m."""
    friction: PositiveFloat = 1.0
    """Sliding friction between body and seat."""


class SceneConfig(_Section):
    """Props the skeletons collide with besides the floor."""

    seat: SeatConfig = SeatConfig()


class EvolutionConfig(_Section):
    """§IV-V: ranking, elitism, cloning of the best, Gaussian mutation."""

    population: Annotated[int, Field(ge=2, le=100_000)] = 10
    """eta, skeletons per iteration."""
    max_iterations: Annotated[int, Field(ge=1, le=1_000_000)] = 40
    """Stop here if not every skeleton stands."""
    sigma: PositiveFloat = 0.05
    """Mutation standard deviation as a fraction of each bone's interval width, once the
    best skeleton stands: local refinement around a solution."""
    search_sigma: PositiveFloat = 0.5
    """The same while no skeleton stands yet: wider, to search (Psi gives little slope
    between ways of falling)."""
    clones_per_iteration: PositiveFloat = 1.0
    """The number of worst skeletons replaced by mutated clones of the best grows by this
    per iteration (Table II): min(population - 1, max(1, ceil((iteration - 1) * this)))."""
    protect_standing: bool = True
    """Skeletons that stand (fitness 0) are never replaced; they pass as elite."""
    polish: Annotated[int, Field(ge=0, le=10_000)] = 0
    """Iterations of polish after success (skelevo.polish): the same operators among the
    standing population ranked by the external impulse each needs, lowest first; a clone
    is kept only if it stands and needs less. 0: none (the paper)."""
    polish_sigma: PositiveFloat = 0.3
    """Polish's mutation standard deviation as a fraction of each bone's interval width."""
    polish_genes: Annotated[int, Field(ge=1, le=10_000)] = 3
    """How many genes, drawn at random, each polish clone's mutation moves (all of them
    when at least the genome's length)."""
    polish_slide_weight: NonNegativeFloat = 0.0
    """x body weight x 1 s per metre: polish ranks by impulse + this x the worse foot's
    slide on the floor (+ the jitter's term; both 0: by impulse alone)."""
    polish_jitter_weight: NonNegativeFloat = 0.0
    """x body weight x 1 s per rad/s²: polish adds this x the motion's jitter to its ranking."""
    optimizer: OptimizerName = "paper"
    """'paper': the operators above (§IV-V). 'cma': CMA-ES (pycma), 'population' genomes
    per iteration. 'random': uniform random search, 'population' genomes per iteration.
    For cma and random the population shown is the best 'population' genomes found so
    far, and success means that many distinct genomes stand."""


STAGE_SECTIONS = ("physics", "tone", "forces", "fitness", "evolution")
"""The config sections a stage may set on top of the task (a partial table each)."""


class StageConfig(_Section):
    """One stage of a task: from the previous stage's end (or the start) to this key pose."""

    name: Annotated[str, Field(pattern=r"^[a-z0-9][a-z0-9-]*$", max_length=40)]
    """Lowercase letters, digits and '-', unique in the task."""
    hold_time: PositiveFloat = 5.0
    """How long the goal must hold, static, s (this stage's physics.static_time; 5 s at the
    last stage, as the paper)."""
    hand_over: Literal["held", "at_rest"] = "held"
    """Where the next stage starts: "held", after the hold; "at_rest", where the hold began
    (the body has just come to rest, and the hold only checks that it stays there, so the
    motion shows no pause). Nothing follows the last stage: there it changes nothing."""
    key_pose: KeyPoseConfig = KeyPoseConfig()
    """The tone's target of this stage (root_pitch is ignored), or a posture found for the
    body; default: standing."""
    goal: GoalConfig | None = None
    """Regions and floor contacts; None: the paper's B1-B3 (fitness.*_box)."""
    physics: dict[str, Any] = Field(default_factory=dict)
    tone: dict[str, Any] = Field(default_factory=dict)
    forces: dict[str, Any] = Field(default_factory=dict)
    fitness: dict[str, Any] = Field(default_factory=dict)
    evolution: dict[str, Any] = Field(default_factory=dict)


class StartConfig(_Section):
    """A task's start, found for the body given by ``skelevo.start_pose``."""

    posture: str
    """A template of joint angles and root pitch to start the search from (e.g. "supine")."""
    contacts: list[PartName] | None = None
    """Parts that must rest on the floor (or seat); left out: the posture's own."""
    pose: PoseConfig | None = None
    """Overrides the template's angles."""
    seat: bool = False
    keep_given: bool = False
    """Try ``poses.seated`` first, reached as ``poses.reach`` says: kept for a body on which
    it rests with the contacts down (``start_pose.given_start_rests``; overlapping bones are
    measured, not refused); for another body the start is found. A task's hand-set start thus stays the same to the
    bit where it fits, and every other body gets its own."""

    @field_validator("contacts")
    @classmethod
    def _some_contacts(cls, v: list[str] | None) -> list[str] | None:
        if v is not None and not v:  # an empty list would silently mean the posture's own
            raise ValueError("expected at least one part (leave the key out for the posture's own contacts)")
        return v


class Config(_Section):
    seed: Annotated[int, Field(ge=0)] = 0
    skeleton: str = "adult-male"
    """A shipped skeleton name or a path to a .skeleton.toml file."""
    task: str = "floor-sit"
    """A shipped task name or a path to a .task.toml file; its sections are applied under
    this file's (see skelevo.tasks)."""
    threads: Annotated[int, Field(ge=0, le=1024)] = 0
    """Native threads for the batched rollout; 0 means one per CPU core."""
    physics: PhysicsConfig = PhysicsConfig()
    poses: PosesConfig = PosesConfig()
    tone: ToneConfig = ToneConfig()
    forces: ForcesConfig = ForcesConfig()
    fitness: FitnessConfig = FitnessConfig()
    scene: SceneConfig = SceneConfig()
    evolution: EvolutionConfig = EvolutionConfig()
    start: StartConfig | None = None
    """The task's start; None: ``poses.seated`` (reached as ``poses.reach`` says)."""
    stages: list[StageConfig] = Field(default_factory=list)
    """The task's stages, learned in order; empty: one stage, the paper's rise to standing."""

    def model_dump(self, **kwargs: Any) -> dict[str, Any]:
        """The config as plain data; keys left at None, and ``stages`` when there are none,
        are left out (TOML has no null, and a config without stages reads as before)."""
        kwargs.setdefault("exclude_none", True)
        data = super().model_dump(**kwargs)
        if not self.stages:
            data.pop("stages", None)
        return data

    @field_validator("stages")
    @classmethod
    def _stages(cls, v: list[StageConfig]) -> list[StageConfig]:
        names = [stage.name for stage in v]
        for k, name in enumerate(names):
            if name in names[:k]:
                raise ValueError(
                    f"stage name {name!r} is used twice (found at stages[{names.index(name) + 1}] and [{k + 1}])"
                )
        return v

    @model_validator(mode="after")
    def _timing(self) -> Config:
        # Checks across sections: the message starts with the key it is about.
        static, cap = self.physics.static_time, self.physics.max_time
        if static >= cap:
            raise ValueError(f"physics.static_time: expected less than physics.max_time ({cap:g} s), found {static:g}")
        burst_end = max([self.forces.tau, *self.forces.extra_bursts]) + self.forces.chi * self.forces.dt
        if burst_end >= cap:
            raise ValueError(
                f"forces.chi: the last burst (its start + chi * dt) must end before physics.max_time ({cap:g} s), "
                f"found {burst_end:g} s"
            )
        return self

    def to_toml(self) -> str:
        """Returns this config as a TOML document that loads back to the same config."""
        return tomli_w.dumps(_plain(self.model_dump()))


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def default_config_text() -> str:
    """Returns the shipped default config (the paper's experiment) as TOML text."""
    return (resources.files("skelevo") / "data" / "default.toml").read_text()


def _locate(model: type[BaseModel], loc: tuple) -> tuple[type[BaseModel] | None, str]:
    """Returns the section model that owns the last key of a pydantic error location."""
    current: type[BaseModel] | None = model
    for part in loc[:-1]:
        field = current.model_fields.get(part) if current is not None else None
        ann = field.annotation if field is not None else None
        # list[Section] and Section | None own the keys of Section
        ann = next((a for a in (ann, *get_args(ann)) if isinstance(a, type) and issubclass(a, BaseModel)), None)
        current = ann
    return current, str(loc[-1]) if loc else ""


def _toml_path(header: str) -> tuple[str, ...]:
    return tuple(p.strip().strip('"') for p in header.split("."))


def line_of(text: str, loc: tuple) -> str:
    """Returns " (line N)" for the line of ``text`` that sets the key at ``loc`` (or, if
    no line sets it, the nearest enclosing key or table), or "". Integers in ``loc`` index
    arrays of tables (``[[stages]]``)."""
    arrays: dict[tuple, int] = {}  # array-of-tables path -> index of its last table so far
    places: dict[tuple, int] = {}  # full path (with array indices) -> line number
    current: tuple = ()

    def full(path: tuple[str, ...]) -> tuple:
        out: tuple = ()
        for part in path:
            out += (part,)
            if out in arrays:
                out += (arrays[out],)
        return out

    for number, line in enumerate(text.splitlines(), 1):
        stripped = line.split("#")[0].strip()
        if stripped.startswith("[["):
            path = _toml_path(stripped.strip("[] "))
            prefix = full(path[:-1]) + (path[-1],)
            arrays[prefix] = arrays.get(prefix, -1) + 1
            current = prefix + (arrays[prefix],)
            places.setdefault(current, number)
        elif stripped.startswith("["):
            current = full(_toml_path(stripped.strip("[] ")))
            places.setdefault(current, number)
        elif "=" in stripped:
            places.setdefault(current + (stripped.split("=")[0].strip().strip('"'),), number)
    for end in range(len(loc), 0, -1):
        if tuple(loc[:end]) in places:
            return f" (line {places[tuple(loc[:end])]})"
    return ""


_UNION_BRANCHES = {"int", "str", "float", "bool"}  # pydantic adds these to union error locations


def _key_text(loc: tuple) -> str:
    """Returns a location as a person reads it: ``stages[2].tone.ramp_time`` (1-based stage)."""
    out = ""
    for part in loc:
        if isinstance(part, str) and not part.isprintable():  # a key with a newline or a tab: quoted, on one line
            part = repr(part)
        out += (
            f"[{part + 1}]" if isinstance(part, int) and out.endswith("stages") else (f".{part}" if out else str(part))
        )
    return out


def _describe(error: dict, text: str, prefix: tuple = ()) -> str:
    full = tuple(p for p in error["loc"] if p not in _UNION_BRANCHES and not str(p).startswith("function-"))
    loc = tuple(p for p in full if not isinstance(p, int))
    key = _key_text(prefix + full) or "(top level)"
    where = key + ("" if error["type"] == "missing" else line_of(text, prefix + full))
    if error["type"] == "extra_forbidden":
        owner, last = _locate(Config, loc)
        if prefix == () and loc[:1] == ("stages",):
            owner, last = _locate(StageConfig, loc[1:])
        hint = ""
        if owner is not None:
            known = list(owner.model_fields)
            close = difflib.get_close_matches(last, known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known keys: {', '.join(known)}"
        return f"unknown key {where}{hint}"
    found = error.get("input")
    found_text = "" if isinstance(found, dict) else f", found {found!r}"
    message = error["msg"].removeprefix("Value error, ")
    across = not full or full[-1] == "goal"  # a check across keys (a config's, a goal's) names its key
    if across and error["type"] == "value_error" and ": " in message:
        inner, message = message.split(": ", 1)
        path = full[:-1] + tuple(inner.split(".")) if full else tuple(inner.split("."))
        key = _key_text(prefix + path)
        where = key + line_of(text, prefix + path)
    if error["type"] == "value_error" and "found" in message:
        found_text = ""  # the validator's message already says what it found
    if error["type"] in ("model_type", "model_attributes_type", "dict_type"):
        message = "expected a table of keys"
    return f"{where}: {message}{found_text}"


def stage_config(config: Config, k: int) -> Config:
    """Returns the whole config of stage k (0-based) of a staged config: the config
    without its stages, then this stage's hold time (physics.static_time), key pose (the
    tone's target, poses.standing) and goal (fitness.goal), then its partial sections (in
    which the user's config file and command line are already merged, see with_overrides)."""
    stage = config.stages[k]
    data = config.model_dump()
    data.pop("stages", None)
    key_pose = {"root_pitch": 0.0, **stage.key_pose.model_dump(exclude={"root_pitch"}, exclude_none=True)}
    own = {"physics": {"static_time": stage.hold_time}, "poses": {"standing": key_pose}, "fitness": {}}
    if stage.goal is not None:
        own["fitness"]["goal"] = stage.goal.model_dump(exclude_none=True)
    data = _merge(data, own)
    data = _merge(data, {s: getattr(stage, s) for s in STAGE_SECTIONS if getattr(stage, s)})
    return Config.model_validate(data)


def _check_stages(config: Config, source: str, text: str) -> None:
    """Raises ConfigError (file, key, line) unless every stage resolves to a valid config."""
    for k in range(len(config.stages)):
        try:
            stage_config(config, k)
        except ValidationError as exc:
            error = exc.errors()[0]
            stage = config.stages[k]
            loc = tuple(error["loc"])
            if loc[:2] == ("fitness", "goal"):
                error = {**error, "loc": ("goal", *loc[2:])}
            elif (
                not loc
                and error["msg"].startswith("Value error, physics.static_time:")
                and "static_time" not in stage.physics
            ):
                error = {**error, "msg": error["msg"].replace("physics.static_time:", "hold_time:", 1)}
            raise ConfigError(f"{source}: {_describe(error, text, ('stages', k))}") from None


def parse_config(data: dict, source: str = "<config>", text: str = "") -> Config:
    """Returns the validated config for a TOML document already parsed into ``data``.

    Keys missing from ``data`` keep their defaults. Raises ConfigError naming ``source``.
    """
    try:
        config = Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_describe(exc.errors()[0], text)}") from None
    _check_stages(config, source, text)
    return config


def _read_toml(path: str | Path | None) -> tuple[dict, str, str]:
    """Returns (data, text, source name) of a config file, or of the shipped default."""
    if path is None:
        text, source = default_config_text(), "default config"
    else:
        try:
            text = Path(path).read_text()
        except FileNotFoundError:
            raise ConfigError(f"{path}: config file does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read config file ({exc})") from None
        source = str(path)
    try:
        return tomllib.loads(text), text, source
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: TOML syntax error: {exc}") from None


def load_config(
    path: str | Path | None = None, *, task: str | None = None, skeleton: str | None = None, whole: bool = False
) -> Config:
    """Returns the config in a TOML file, or the shipped default when ``path`` is None,
    with its task applied under it: defaults < task < the task's section for the skeleton
    < the file. ``task`` and ``skeleton`` (command-line choices) replace the file's.
    whole: the file is a whole config as a run directory stores it (``Config.to_toml``):
    its task is not applied again, so that a shipped task changed since the run was made
    does not change the run's config."""
    default_data, default_text, _ = _read_toml(None)
    config = parse_config(default_data, "default config", default_text)
    data, text, source = _read_toml(path) if path is not None else ({}, "", "default config")
    if whole:
        return with_overrides(config, data, source, text)
    names = {
        "task": task or data.get("task", config.task),
        "skeleton": skeleton or data.get("skeleton", config.skeleton),
    }
    for key, value in names.items():
        if not isinstance(value, str):
            raise ConfigError(f"{source}: {key}: expected a name or a path, found {value!r}")
        if Path(value).is_file():  # recorded absolute, so that the run's config.toml loads from anywhere
            names[key] = str(Path(value).resolve())
    try:
        task_document, task_source, task_text = load_task(names["task"])
    except ConfigError as exc:  # named where the choice was made: the command line or the file
        named = ConfigError(str(exc), field="task") if task else ConfigError(f"{source}: task: {exc}")
        raise named from None
    try:
        load_skeleton(names["skeleton"])
    except ConfigError as exc:
        named = ConfigError(str(exc), field="skeleton") if skeleton else ConfigError(f"{source}: skeleton: {exc}")
        raise named from None
    common, for_skeleton = task_overrides(task_document, names["skeleton"])
    config = with_overrides(config, common, task_source, task_text)
    config = with_overrides(config, for_skeleton, f"{task_source} [skeleton.{skeleton_key(names['skeleton'])}]")
    if "start" in data:  # a file's [start] replaces the task's whole (its keys describe another start)
        config = config.model_copy(update={"start": None})
    config = with_overrides(config, data, source, text)  # unset keys keep the default's
    return with_overrides(config, names, "command line")


def with_overrides(config: Config, overrides: dict, source: str, text: str = "") -> Config:
    """Returns ``config`` with the keys of a partial config document replaced, validated.

    overrides: nested like the TOML file ({"forces": {"chi": 10}}). Raises ConfigError
    naming ``source``. Overrides of a staged config that do not set the stages themselves
    apply to every stage too: what a user's config file or command line sets wins over
    what a stage sets (defaults < task < stage < --config file < command line).
    """
    data = _merge(config.model_dump(), overrides)
    layer = {k: v for k, v in overrides.items() if k in STAGE_SECTIONS and isinstance(v, dict)}
    if config.stages and "stages" not in overrides and layer:
        data["stages"] = [_merge(stage, layer) for stage in data["stages"]]
    return parse_config(data, source, text)


def _merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out
