"""Eqs. (2)-(4): how far a settled skeleton is from standing, and whether its rise was plausible.

Psi = Psi1 + Psi2 + Psi3 + plausibility penalty + settling penalty, in metres (the
settling penalty is a fixed amount). Psi is exactly 0 when, and only when, the skeleton
stands:

- Psi1 (feet, Eq. 2): the directed Hausdorff distance from the feet to B1,
  max over the 8 sole corners of the distance to B1, where B1 is the box's floor area
  thickened by ``ground_tolerance`` above and below the floor. A foot in the air above
  B1 is not on it: its distance grows with its height. Outside B1 it grows linearly.
- Psi2 (hips, Eq. 3): the Euclidean distance from the hip centroid to the volume B2;
  0 inside, the distance to the nearest point of B2 outside. The paper writes the
  distance between the centroid and the box's centre, which is 0 only at one point; the
  distance to the box is what makes "inside the box gives 0" true.
- Psi3 (head, Eq. 4): the same for the head centroid and B3.
- Plausibility (not a throw): ``violation_weight`` times the metres by which the peak
  foot lift exceeds ``max_foot_lift`` plus the metres by which the peak centre of mass
  exceeds its final height (or, for a body that did not end upright, the standing pose's
  centre-of-mass height, whichever is higher) plus ``max_com_rise``.
- Settling: ``unsettled_penalty`` when the skeleton was not static for
  ``physics.static_time`` before ``physics.max_time``. A diverged simulation gets
  Psi = inf.

Box footprints are relative to the centre of the feet in the seated start state (x, y);
the height bands of B2 and B3 are placed from the body's own dimensions: multiples of its
standing hip height (leg length) and of its stature.

A stage with a goal (``fitness.goal``, from a task's ``[stages.goal]``) generalises B1-B3:
Psi1 is the sum over its regions of the largest distance of a part's points to the
part's region (the directed Hausdorff distance, 0 inside), Psi2 the sum over its contact
parts of the largest height of one of the part's bones above ``ground_tolerance``, Psi3
is 0; plausibility and settling are as above. Psi is 0 exactly when the goal holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from skelevo.config import Box, FitnessConfig, GoalConfig
from skelevo.parts import PartReader
from skelevo.simulation import Outcome, Scene


def distance_to_box(points: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Returns the Euclidean distance of each point to an axis-aligned box (0 inside).

    points: (..., 3) m. lower, upper: (3,) box corners, m. Returns (...).
    """
    outside = np.maximum(lower - points, 0.0) + np.maximum(points - upper, 0.0)
    return np.linalg.norm(outside, axis=-1)


def _bounds(box: Box, origin: np.ndarray, z: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    lower = np.array([origin[0] + box.x[0], origin[1] + box.y[0], z[0]])
    upper = np.array([origin[0] + box.x[1], origin[1] + box.y[1], z[1]])
    return lower, upper


@dataclass(frozen=True)
class Goal:
    """The three boxes in world coordinates, as (lower, upper) corner pairs, m, and the
    centre of the seated feet they are placed from (x, y)."""

    origin: np.ndarray
    feet: tuple[np.ndarray, np.ndarray]
    hips: tuple[np.ndarray, np.ndarray]
    head: tuple[np.ndarray, np.ndarray]

    @property
    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Returns the boxes to draw, (lower, upper) m."""
        return [self.feet, self.hips, self.head]


@dataclass(frozen=True)
class StageGoal:
    """A stage's goal in world coordinates: part -> (lower, upper) region corners, m
    (+-inf where unbounded), the contact parts, the ground tolerance (m), and the centre
    of the stage's start feet the regions are placed from (x, y)."""

    origin: np.ndarray
    regions: dict[str, tuple[np.ndarray, np.ndarray]]
    contacts: tuple[str, ...]
    tolerance: float
    reader: PartReader

    @property
    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Returns the regions to draw, (lower, upper) m, unbounded sides cut at 0.3 m
        around the origin (within a skeleton's place in a row) and at 0-2.2 m height."""
        near = np.array([self.origin[0] - 0.3, self.origin[1] - 0.3, 0.0])
        far = np.array([self.origin[0] + 0.3, self.origin[1] + 0.3, 2.2])
        return [(np.maximum(lo, near), np.minimum(hi, far)) for lo, hi in self.regions.values()]


def _start_feet_centre(scene: Scene) -> np.ndarray:
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, scene.seated_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    soles = data.sensordata[scene.built.sensors.soles].reshape(-1, 3)
    return soles[:, :2].mean(axis=0)


def _stage_goal(scene: Scene, goal: GoalConfig, origin: np.ndarray) -> StageGoal:
    leg, stature = scene.built.standing_hip_height, scene.built.skeleton.stature
    regions = {}
    for name, region in goal.regions().items():
        scale = leg if name == "hips" else stature
        bounds = [
            (origin[0] + region.x[0], origin[0] + region.x[1]) if region.x else (-np.inf, np.inf),
            (origin[1] + region.y[0], origin[1] + region.y[1]) if region.y else (-np.inf, np.inf),
            (scale * region.z[0], scale * region.z[1]) if region.z else (-np.inf, np.inf),
        ]
        regions[name] = (np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds]))
    tol = scene.config.fitness.ground_tolerance
    return StageGoal(origin, regions, tuple(goal.contacts), tol, PartReader(scene.built))


def make_goal(scene: Scene) -> Goal | StageGoal:
    """Returns the boxes placed around the feet of the seated start state (or, for a stage
    with a goal, its regions placed so)."""
    cfg: FitnessConfig = scene.config.fitness
    origin = _start_feet_centre(scene)
    if cfg.goal is not None:
        return _stage_goal(scene, cfg.goal, origin)
    tol = cfg.ground_tolerance
    leg, stature = scene.built.standing_hip_height, scene.built.skeleton.stature
    return Goal(
        origin=origin,
        feet=_bounds(cfg.feet_box, origin, (-tol, tol)),
        hips=_bounds(cfg.hips_box, origin, (cfg.hips_height[0] * leg, cfg.hips_height[1] * leg)),
        head=_bounds(cfg.head_box, origin, (cfg.head_height[0] * stature, cfg.head_height[1] * stature)),
    )


@dataclass(frozen=True)
class Fitness:
    """Psi and its parts for a batch of n skeletons; every array has shape (n,).

    peak_com: highest centre of mass, m. peak_foot_lift: highest lowest-sole-point of
    either foot, m. impulse_bw: total external impulse / (body weight x 1 s). foot_slide:
    the worse foot's travel on the floor, m; jitter: mean |second difference| of the hinge
    angles, rad/s² (neither is part of Psi: polish may prefer less of them; NaN unless the
    config's polish weighs them).
    """

    psi: np.ndarray
    psi1: np.ndarray
    psi2: np.ndarray
    psi3: np.ndarray
    plausibility: np.ndarray
    standing: np.ndarray
    settled: np.ndarray
    diverged: np.ndarray
    peak_com: np.ndarray
    final_com: np.ndarray
    peak_foot_lift: np.ndarray
    impulse_bw: np.ndarray
    foot_slide: np.ndarray
    jitter: np.ndarray

    def reason(self, i: int) -> str:
        """Returns a short word on why skeleton i does or does not stand."""
        if self.diverged[i]:
            return "diverged"
        if self.standing[i]:
            return "standing"
        if self.plausibility[i] > 0 and self.psi1[i] + self.psi2[i] + self.psi3[i] == 0:
            return "thrown"
        if not self.settled[i]:
            return "not settled"
        return "not standing"


def stage_distances(scene: Scene, goal: StageGoal, final_state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns (region distance, contact distance) of each final state (n x nstate), m."""
    nq = scene.model.nq
    regions, contacts = np.zeros(len(final_state)), np.zeros(len(final_state))
    for i, state in enumerate(final_state):
        if not np.isfinite(state).all():
            regions[i] = np.inf
            continue
        goal.reader.pose(state[1 : 1 + nq])
        regions[i] = sum(
            float(distance_to_box(goal.reader.points(name), lo, hi).max()) for name, (lo, hi) in goal.regions.items()
        )
        contacts[i] = sum(
            float(np.maximum(goal.reader.floor_gaps(name) - goal.tolerance, 0.0).max()) for name in goal.contacts
        )
    return regions, contacts


def score(scene: Scene, goal: Goal | StageGoal, genomes: np.ndarray, outcome: Outcome) -> Fitness:
    """Returns the fitness of each genome (n x n_active, N·s) from its simulated outcome."""
    cfg = scene.config.fitness
    layout = scene.built.sensors
    final = outcome.final_sensors
    n = len(final)
    final_com = final[:, layout.com][:, 2]

    if isinstance(goal, StageGoal):
        psi1, psi2 = stage_distances(scene, goal, outcome.final_state)
        psi3 = np.zeros(n)
    else:
        soles = final[:, layout.soles].reshape(n, -1, 3)
        hips = final[:, layout.hips].reshape(n, -1, 3).mean(axis=1)
        head = final[:, layout.head]
        psi1 = distance_to_box(soles, *goal.feet).max(axis=1)
        psi2 = distance_to_box(hips, *goal.hips)
        psi3 = distance_to_box(head, *goal.head)
    upright = psi1 + psi2 + psi3 == 0
    com_limit = np.where(upright, final_com, np.maximum(final_com, scene.built.standing_com_height))
    com_limit = com_limit + cfg.max_com_rise
    plausibility = cfg.violation_weight * (
        np.maximum(outcome.peak_foot_lift - cfg.max_foot_lift, 0.0) + np.maximum(outcome.peak_com - com_limit, 0.0)
    )
    unsettled = np.where(outcome.settled, 0.0, cfg.unsettled_penalty)
    psi = psi1 + psi2 + psi3 + plausibility + unsettled
    psi = np.where(outcome.diverged | ~np.isfinite(psi), np.inf, psi)
    weight = scene.built.skeleton.mass * -scene.model.opt.gravity[2]  # N
    return Fitness(
        psi=psi,
        psi1=psi1,
        psi2=psi2,
        psi3=psi3,
        plausibility=plausibility,
        standing=psi == 0,
        settled=outcome.settled,
        diverged=outcome.diverged,
        peak_com=outcome.peak_com,
        final_com=final_com,
        peak_foot_lift=outcome.peak_foot_lift,
        impulse_bw=scene.plan.external_impulse(genomes) / weight,
        foot_slide=outcome.foot_slide,
        jitter=outcome.jitter,
    )
