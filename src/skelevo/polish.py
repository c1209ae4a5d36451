"""Polish (issue 13, not in the paper): less invisible help once every skeleton stands.

After a run succeeds, ``evolution.polish`` more iterations of the paper's own operators
(ranking, elitism, cloning of the best, Gaussian mutation) run among the standing
population with another ranking: by the external impulse the motion needs (a multiple
of body weight x 1 s), lowest first, instead of by Psi (0 for all of them). Two changes
to the operators, both measured (docs/method.md, "Polish"): an iteration's eta - 1
clones are evaluated one after another, each a clone of the member needing least help
at that moment, so an improvement is built on at once; and each clone's mutation moves
only a few of its genes (``evolution.polish_genes``, drawn at random): the least help
lies where some impulses are at their upper bound and the rest at their lower one, and
near it a clone that moves every gene at once almost always falls. A clone replaces the
member needing most help only if it still stands and needs less external impulse than
that member, so every skeleton keeps standing and no member's need grows. A genome's
external impulse is known without simulating it (chi x the sum of its impulses / body
weight); whether it stands is simulated. With ``evolution.polish_slide_weight`` or
``polish_jitter_weight`` > 0 the need is the impulse plus each weight times the worse
foot's slide on the floor (m) or the jitter (rad/s²), as the simulation measures them:
a clone that needs a little more impulse but skates or shakes less can then win.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skelevo import operators
from skelevo.config import Config
from skelevo.evolution import EvolutionResult
from skelevo.fitness import Fitness
from skelevo.impulses import ImpulsePlan


@dataclass(frozen=True)
class PolishStep:
    """One polish iteration: 0-based members replaced by accepted clones (each once,
    ascending), and afterwards the impulse of every member, (population,) x body weight x 1 s."""

    iteration: int  # 1-based, counted from the first polish iteration
    evaluations: int
    replaced: tuple[int, ...]
    impulse: np.ndarray


@dataclass
class PolishResult:
    """The polished population (population x n_genes, N·s) and its history."""

    population: np.ndarray
    impulse: np.ndarray  # (population,) after the last iteration
    best: int  # 0-based: the member needing least (impulse, plus the weighted measures)
    steps: list[PolishStep] = field(default_factory=list)
    measured: dict[str, np.ndarray] = field(default_factory=dict)  # the weighted measures, (population,) each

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
    genes: int,
    rng: np.random.Generator,
    on_step: Callable[[PolishStep], None] | None = None,
    weights: dict[str, float] | None = None,
    measured: dict[str, np.ndarray] | None = None,
) -> PolishResult:
    """Returns the population after ``iterations`` polish iterations.

    population: (eta x n_genes) genomes that all stand, N·s. impulse: (eta,) their external
    impulse, x body weight x 1 s. sigma: mutation sd as a fraction of each interval;
    genes: how many genes each clone's mutation moves (all of them when >= n_genes).
    Each iteration evaluates eta - 1 clones one after another: a mutated clone of the
    member needing least replaces the member needing most where the clone stands and
    needs less than that member. The need is the impulse, plus for each measure of
    ``weights`` ({Fitness field: weight}: "foot_slide" x body weight x 1 s per metre,
    "jitter" per rad/s²) its weight times the member's value; measured holds those values
    of the members given, (eta,) each.
    """
    population, impulse = population.copy(), np.asarray(impulse, dtype=float).copy()
    weights = {k: w for k, w in (weights or {}).items() if w > 0}
    values = {k: np.asarray((measured or {})[k], dtype=float).copy() for k in weights}  # KeyError: a caller's mistake

    def need() -> np.ndarray:
        return impulse + sum(w * values[k] for k, w in weights.items()) if weights else impulse

    width = plan.beta - plan.alpha
    result = PolishResult(population, impulse, int(operators.rank(need())[0]), measured=values)
    for iteration in range(1, iterations + 1):
        replaced = set()
        for _ in range(len(population) - 1):  # one clone at a time: each of the best so far
            needs = need()
            order = operators.rank(needs)
            best, worst = int(order[0]), int(order[-1])
            clone = operators.clip(mutate_some(rng, population[best], 1, sigma * width, genes), plan.alpha, plan.beta)
            fitness = evaluate(clone)
            clone_need = fitness.impulse_bw[0] + sum(w * getattr(fitness, k)[0] for k, w in weights.items())
            if fitness.standing[0] and clone_need < needs[worst]:
                population[worst], impulse[worst] = clone[0], fitness.impulse_bw[0]
                for k in weights:
                    values[k][worst] = getattr(fitness, k)[0]
                replaced.add(worst)
        step = PolishStep(iteration, len(population) - 1, tuple(sorted(replaced)), impulse.copy())
        result.steps.append(step)
        if on_step is not None:
            on_step(step)
    result.population, result.impulse, result.best = population, impulse, int(operators.rank(need())[0])
    return result


def polish_run(evaluate: Callable[[np.ndarray], Fitness], plan: ImpulsePlan, config: Config, result: EvolutionResult):
    """Returns the polished last population of a successful evolution (of a staged run:
    of its last stage), with config.evolution's polish settings.

    evaluate: the run's backend (any). Its generator is the run's seed with stream 3 (the
    bone screen's is 1), so a resumed run polishes to the same result."""
    last = result.history[-1]
    evolution = config.evolution
    weights = {"foot_slide": evolution.polish_slide_weight, "jitter": evolution.polish_jitter_weight}
    # The members' slide and jitter are not recorded by the evolution: simulated once more when they count.
    measured = evaluate(last.forces) if any(weights.values()) else None
    return polish(
        evaluate,
        plan,
        last.forces,
        last.skeletons["impulse_bw"],
        evolution.polish,
        evolution.polish_sigma,
        evolution.polish_genes,
        np.random.default_rng([config.seed, 3]),
        weights=weights,
        measured=None if measured is None else {k: getattr(measured, k) for k in weights},
    )


def polish_line(result: EvolutionResult, polished: PolishResult) -> str:
    """Returns the line saying what polish did to the best's external impulse."""
    last = result.history[-1]
    before, after = last.skeletons["impulse_bw"][last.best], polished.impulse[polished.best]
    return (
        f"polish: {len(polished.steps)} iterations, {polished.evaluations} evaluations: the best needs {after:.3f} x "
        f"body weight x 1 s of external impulse, was {before:.3f} ({100 * (1 - after / before):.0f} % less)"
    )


def mutate_some(rng: np.random.Generator, parent: np.ndarray, n: int, sigma: np.ndarray, genes: int) -> np.ndarray:
    """Returns n clones of the parent (n_genes,), each with Gaussian noise of sd sigma
    (n_genes,) on ``genes`` of its genes drawn at random (every gene when genes >= n_genes)."""
    step = operators.mutate(rng, np.zeros((n, len(parent))), sigma)
    if genes < len(parent):
        moved = np.zeros(step.shape, dtype=bool)
        for row in moved:
            row[rng.choice(len(parent), genes, replace=False)] = True
        step = np.where(moved, step, 0.0)
    return parent + step
