"""The evaluator: forces in, fitness out. Backends wrap this one function.

``Evaluator(config)`` builds the scene once (skeleton -> model -> seated state ->
impulse plan -> goal boxes) and evaluates batches of genomes with native threads. The
evolution loop only ever calls it; it never knows how the physics ran.
"""

from __future__ import annotations

import numpy as np

from skelevo.config import Config
from skelevo.fitness import Fitness, Goal, make_goal, score
from skelevo.impulses import ImpulsePlan
from skelevo.simulation import Outcome, Scene, Simulator, make_scene


def evaluate(
    simulator: Simulator, goal: Goal, genomes: np.ndarray, keep_trajectory: bool = False
) -> tuple[Fitness, Outcome]:
    """Returns the fitness and raw outcome of each genome (n x n_active impulses, N·s)."""
    outcome = simulator.run(genomes, keep_trajectory=keep_trajectory)
    return score(simulator.scene, goal, genomes, outcome), outcome


class Evaluator:
    """Evaluates genomes for one experiment with a persistent native thread pool."""

    def __init__(self, config: Config, threads: int | None = None):
        self.scene: Scene = make_scene(config)
        self.goal: Goal = make_goal(self.scene)
        self.simulator = Simulator(self.scene, threads=config.threads if threads is None else threads)

    @property
    def plan(self) -> ImpulsePlan:
        """Returns the active bones, their feasible intervals and the burst's steps."""
        return self.scene.plan

    def __call__(self, genomes: np.ndarray) -> Fitness:
        """Returns the fitness of each genome (n x n_active impulses, N·s)."""
        return evaluate(self.simulator, self.goal, genomes)[0]

    def close(self) -> None:
        self.simulator.close()

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
