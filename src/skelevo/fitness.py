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
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from skelevo.config import Box, FitnessConfig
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


def make_goal(scene: Scene) -> Goal:
    """Returns the boxes placed around the feet of the seated start state."""
    cfg: FitnessConfig = scene.config.fitness
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, scene.seated_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    soles = data.sensordata[scene.built.sensors.soles].reshape(-1, 3)
    origin = soles[:, :2].mean(axis=0)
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
    either foot, m. impulse_bw: total external impulse / (body weight x 1 s).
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


def score(scene: Scene, goal: Goal, genomes: np.ndarray, outcome: Outcome) -> Fitness:
    """Returns the fitness of each genome (n x n_active, N·s) from its simulated outcome."""
    cfg = scene.config.fitness
    layout = scene.built.sensors
    final = outcome.final_sensors
    n = len(final)
    soles = final[:, layout.soles].reshape(n, -1, 3)
    hips = final[:, layout.hips].reshape(n, -1, 3).mean(axis=1)
    head = final[:, layout.head]
    final_com = final[:, layout.com][:, 2]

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
    chi = scene.config.forces.chi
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
        impulse_bw=chi * np.asarray(genomes).sum(axis=1) / weight,
    )
