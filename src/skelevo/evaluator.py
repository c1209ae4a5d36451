"""The evaluator: forces in, fitness out. Backends wrap this one function.

``evaluate(simulator, goal, genomes)`` simulates a batch of genomes and scores them; it
is the only place where physics turns into fitness. A backend is anything with the
``Backend`` interface: it holds the scene and calls ``evaluate`` somewhere.
``Evaluator(config)`` is the in-process backend (native threads through
``mujoco.rollout``); ``skelevo.backends.ray.RayEvaluator`` splits the genomes into
batches over Ray workers that each build the scene once. The evolution loop only ever
calls a backend; it never knows where the physics ran. Each genome's outcome is
independent of the batch it ran in (see ``simulation``), so every backend gives the
same fitness, bit for bit.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from skelevo.config import Config, stage_config
from skelevo.fitness import Fitness, Goal, StageGoal, make_goal, score
from skelevo.impulses import ImpulsePlan
from skelevo.simulation import Outcome, Scene, Simulator, StageStart, make_scene


def evaluate(
    simulator: Simulator, goal: Goal | StageGoal, genomes: np.ndarray, keep_trajectory: bool = False
) -> tuple[Fitness, Outcome]:
    """Returns the fitness and raw outcome of each genome (n x n_active impulses, N·s).

    With keep_trajectory the outcome carries each skeleton's states (nstep x nstate)."""
    outcome = simulator.run(genomes, keep_trajectory=keep_trajectory)
    return score(simulator.scene, goal, genomes, outcome), outcome


@dataclasses.dataclass(frozen=True)
class KeptMotion:
    """One genome's simulated motion, as an evaluation left it (``Evaluator.keep_motions``)."""

    qpos: np.ndarray  # (steps x nq) at the physics timestep, from time 0 until it settled or ended
    settled: bool
    psi: float
    standing: bool

    @classmethod
    def of(cls, fitness: Fitness, outcome: Outcome, k: int, nq: int) -> KeptMotion:
        """Returns genome k's motion from an evaluation with its trajectory (of each state, only qpos)."""
        qpos = outcome.trajectory[k][:, 1 : 1 + nq].copy()
        return cls(qpos, bool(outcome.settled[k]), float(fitness.psi[k]), bool(fitness.standing[k]))


def merge(parts: list[Fitness]) -> Fitness:
    """Returns the fitness of consecutive batches as one, in the order of ``parts``."""
    return Fitness(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Fitness)})


class Backend(Protocol):
    """What the evolution loop and the commands need from an evaluator, wherever it runs."""

    scene: Scene  # the experiment's scene, built in this process (plan, seated state)

    def __call__(self, genomes: np.ndarray) -> Fitness:
        """Returns the fitness of each genome (n x n_active impulses, N·s), in order."""
        ...

    @property
    def steps_simulated(self) -> int:
        """Returns the physics steps simulated so far, summed over skeletons."""
        ...

    def describe(self) -> dict:
        """Returns where the evaluations run, for the run's record."""
        ...

    def close(self) -> None: ...


class Evaluator:
    """Evaluates genomes for one experiment with a persistent native thread pool."""

    def __init__(self, config: Config, threads: int | None = None, start: StageStart | None = None):
        """start: a chained stage's start (skelevo.stages); None: the config's start pose.
        Of a staged config, the evaluator is its first stage's (skelevo.stages runs the rest)."""
        if config.stages:
            config = stage_config(config, 0)
        self.scene: Scene = make_scene(config, start)
        self.goal: Goal | StageGoal = make_goal(self.scene)
        self.simulator = Simulator(self.scene, threads=config.threads if threads is None else threads)
        # Genome bytes -> its motion, once keep_motions() is called: what a run's video and
        # 3D view show, kept from the evolution's own simulations instead of simulated again.
        self.motions: dict[bytes, KeptMotion] | None = None
        self._keeping = False

    def keep_motions(self, keep: bool = True) -> None:
        """From now on, keeps the motion of every genome evaluated in ``motions`` (keep
        False: stops keeping them, and keeps those kept)."""
        self._keeping = keep
        if keep and self.motions is None:
            self.motions = {}

    @property
    def plan(self) -> ImpulsePlan:
        """Returns the active bones, their feasible intervals and the burst's steps."""
        return self.scene.plan

    @property
    def steps_simulated(self) -> int:
        return self.simulator.steps_simulated

    def describe(self) -> dict:
        return {"backend": "threads", "threads": self.simulator.threads}

    def __call__(self, genomes: np.ndarray) -> Fitness:
        """Returns the fitness of each genome (n x n_active impulses, N·s)."""
        fitness, outcome = evaluate(self.simulator, self.goal, genomes, keep_trajectory=self._keeping)
        if self._keeping:
            for k, genome in enumerate(np.atleast_2d(np.asarray(genomes, dtype=float))):
                self.motions[genome.tobytes()] = KeptMotion.of(fitness, outcome, k, self.scene.model.nq)
        return fitness

    def close(self) -> None:
        self.simulator.close()

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
