"""§IV-V: the evolution loop. Evaluate, rank, keep the best, clone it over the worst,
mutate the clones, repeat until every skeleton stands or the iteration limit.

Reading of Table II (documented in docs/method.md): at iteration nu the population is
evaluated and ranked; the best passes unchanged; the ``clones_count(nu)`` worst (1, 1,
2, 3, ... growing with nu) are replaced by clones of the best and mutated; the rest are
the elite and pass unchanged. With ``protect_standing`` a skeleton that already stands
is never replaced, so the population only gains standing skeletons. Individuals whose
forces did not change are never simulated again: the simulation is deterministic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skelevo.config import EvolutionConfig
from skelevo.fitness import Fitness
from skelevo.impulses import ImpulsePlan
from skelevo.operators import choose_replaced, clip, clone, clones_count, mutate, rank

PER_SKELETON = ("psi", "standing", "settled", "diverged", "peak_com", "peak_foot_lift", "impulse_bw")


@dataclass
class Iteration:
    """One row of Table II plus every skeleton's fitness. Indices are 0-based here."""

    iteration: int
    best: int
    cloned: list[int]
    elite: list[int]
    skeletons: dict[str, np.ndarray]  # PER_SKELETON name -> (eta,)
    reasons: list[str]
    forces: np.ndarray  # (eta x n_active) N·s, the genomes evaluated at this iteration

    @property
    def fitness(self) -> np.ndarray:
        """Returns Psi of every skeleton, (eta,)."""
        return self.skeletons["psi"]

    @property
    def standing(self) -> np.ndarray:
        """Returns whether each skeleton stands, (eta,) bool."""
        return self.skeletons["standing"]


@dataclass
class EvolutionResult:
    success: bool
    history: list[Iteration] = field(default_factory=list)
    evaluations: int = 0

    @property
    def iterations(self) -> int:
        return len(self.history)


def evolve(
    evaluate: Callable[[np.ndarray], Fitness],
    plan: ImpulsePlan,
    config: EvolutionConfig,
    rng: np.random.Generator,
    on_iteration: Callable[[Iteration], None] | None = None,
) -> EvolutionResult:
    """Returns the history of an evolution of ``config.population`` skeletons.

    evaluate: genomes (n x n_active, N·s) -> Fitness of each. rng: the only source of
    randomness (initial population, mutation noise).
    """
    eta = config.population
    width = plan.beta - plan.alpha
    population = plan.sample(rng, eta)
    first = evaluate(population)
    metrics = {k: np.array(getattr(first, k)) for k in PER_SKELETON}
    reasons = [first.reason(i) for i in range(eta)]
    result = EvolutionResult(success=False, evaluations=eta)

    for nu in range(1, config.max_iterations + 1):
        fitness, standing = metrics["psi"], metrics["standing"]
        order = rank(fitness)
        best = int(order[0])
        done = bool(standing.all())
        if done or nu == config.max_iterations:
            replaced = np.array([], dtype=int)
        else:
            count = clones_count(nu, eta, config.clones_per_iteration)
            replaced = choose_replaced(order, standing, count, config.protect_standing)
        row = Iteration(
            iteration=nu,
            best=best,
            cloned=[int(i) for i in replaced],
            elite=[i for i in range(eta) if i != best and i not in set(replaced.tolist())],
            skeletons={k: v.copy() for k, v in metrics.items()},
            reasons=list(reasons),
            forces=population.copy(),
        )
        result.history.append(row)
        if on_iteration is not None:
            on_iteration(row)
        if done:
            result.success = True
            break
        if len(replaced) == 0:
            continue
        sigma = (config.sigma if standing[best] else config.search_sigma) * width
        population = clone(population, best, replaced)
        population[replaced] = clip(mutate(rng, population[replaced], sigma), plan.alpha, plan.beta)
        fresh = evaluate(population[replaced])
        result.evaluations += len(replaced)
        for k in PER_SKELETON:
            metrics[k][replaced] = getattr(fresh, k)
        for j, i in enumerate(replaced):
            reasons[i] = fresh.reason(j)
    return result
