"""Polish (issue 13, not in the paper): less invisible help once every skeleton stands.

After a run succeeds, ``evolution.polish`` more iterations of the paper's own operators
(ranking, elitism, cloning of the best, Gaussian mutation) run among the standing
population with another ranking: by the external impulse the motion needs (a multiple
of body weight x 1 s), lowest first, instead of by Psi (0 for all of them). A mutated
clone replaces the member it was meant to replace only if it still stands and needs
less external impulse than that member, so every skeleton keeps standing and no
member's need grows. A genome's external impulse is known without simulating it
(chi x the sum of its impulses / body weight); whether it stands is simulated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skelevo import operators
from skelevo.fitness import Fitness
from skelevo.impulses import ImpulsePlan


@dataclass(frozen=True)
class PolishStep:
    """One polish iteration: 0-based members replaced (accepted clones), and afterwards
    the impulse of every member, (population,) x body weight x 1 s."""

    iteration: int  # 1-based, counted from the first polish iteration
    evaluations: int
    replaced: tuple[int, ...]
    impulse: np.ndarray


@dataclass
class PolishResult:
    """The polished population (population x n_genes, N·s) and its history."""

    population: np.ndarray
    impulse: np.ndarray  # (population,) after the last iteration
    best: int  # 0-based: the member needing least impulse
    steps: list[PolishStep] = field(default_factory=list)

    @property
    def evaluations(self) -> int:
        return sum(step.evaluations for step in self.steps)


def polish(
    evaluate: Callable[[np.ndarray], Fitness],
    plan: ImpulsePlan,
    population: np.ndarray,
    impulse: np.ndarray,
    iterations: int,
    sigma: float,
    rng: np.random.Generator,
    on_step: Callable[[PolishStep], None] | None = None,
) -> PolishResult:
    """Returns the population after ``iterations`` polish iterations.

    population: (eta x n_genes) genomes that all stand, N·s. impulse: (eta,) their external
    impulse, x body weight x 1 s. sigma: mutation sd as a fraction of each interval.
    Each iteration the eta - 1 members needing most impulse are replaced by mutated clones
    of the one needing least, where the clone stands and needs less impulse than they do.
    """
    population, impulse = population.copy(), np.asarray(impulse, dtype=float).copy()
    width = plan.beta - plan.alpha
    result = PolishResult(population, impulse, int(operators.rank(impulse)[0]))
    for iteration in range(1, iterations + 1):
        order = operators.rank(impulse)
        best, targets = int(order[0]), np.sort(order[1:])
        clones = operators.clip(
            operators.mutate(rng, np.repeat(population[best : best + 1], len(targets), axis=0), sigma * width),
            plan.alpha,
            plan.beta,
        )
        fitness = evaluate(clones)
        better = fitness.standing & (fitness.impulse_bw < impulse[targets])
        population[targets[better]] = clones[better]
        impulse[targets[better]] = fitness.impulse_bw[better]
        step = PolishStep(iteration, len(clones), tuple(int(i) for i in targets[better]), impulse.copy())
        result.steps.append(step)
        if on_step is not None:
            on_step(step)
    result.population, result.impulse, result.best = population, impulse, int(operators.rank(impulse)[0])
    return result
