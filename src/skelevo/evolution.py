"""The evolution loop: ask the optimizer for genomes, evaluate them, tell it the records,
one iteration at a time, until the optimizer's goal is met (for the paper's: every
skeleton stands) or the iteration limit.

The loop keeps the whole ask/tell history (``EvolutionResult.steps``). An optimizer is a
deterministic function of its seed and of what it was told, so that history is all a run
needs to resume: ``replay`` feeds it to a fresh optimizer without simulating, checking
that it asks for exactly the stored genomes, and ``evolve`` carries on from there. A
resumed run gives the same result as one that was never interrupted.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from skelevo.errors import ConfigError
from skelevo.fitness import Fitness
from skelevo.optimizers import PER_SKELETON, Iteration, Optimizer, Records


@dataclass(frozen=True)
class Step:
    """One ask/tell exchange: the genomes asked (k x n_active, N·s) and their records."""

    genomes: np.ndarray
    records: Records


@dataclass
class EvolutionResult:
    success: bool
    history: list[Iteration] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)

    @property
    def iterations(self) -> int:
        return len(self.history)

    @property
    def evaluations(self) -> int:
        """Returns how many genomes were simulated in the whole run."""
        return sum(len(step.genomes) for step in self.steps)

    @property
    def diverged(self) -> int:
        """Returns how many of those simulations diverged (infinite fitness)."""
        return sum(row.diverged for row in self.history)


def _empty_records() -> Records:
    return Records({k: np.array([]) for k in PER_SKELETON}, [])


def replay(optimizer: Optimizer, steps: Sequence[Step]) -> EvolutionResult:
    """Returns the run so far rebuilt from the steps of an earlier run with the same
    optimizer and seed, without simulating; leaves the optimizer where that run was.

    Raises ConfigError if the optimizer asks for other genomes than the stored ones.
    """
    result = EvolutionResult(success=False)
    for number, stored in enumerate(steps, 1):
        if optimizer.finished:
            raise ConfigError(f"the checkpoint goes on after the run ended, at iteration {number}")
        asked = optimizer.ask()
        if asked.shape != stored.genomes.shape or not np.array_equal(asked, stored.genomes):
            raise ConfigError(f"iteration {number} of the checkpoint is not what this optimizer asks (changed code?)")
        result.history.append(optimizer.tell(stored.records))
        result.steps.append(stored)
    result.success = optimizer.success
    return result


def evolve(
    evaluate: Callable[[np.ndarray], Fitness],
    optimizer: Optimizer,
    on_iteration: Callable[[Iteration, EvolutionResult], None] | None = None,
    resume: EvolutionResult | None = None,
) -> EvolutionResult:
    """Returns the history of a run of ``optimizer`` over ``evaluate``.

    evaluate: genomes (n x n_active, N·s) -> Fitness of each. on_iteration: called after
    each new iteration with its row and the run so far (to print it, to checkpoint it).
    resume: the run so far, from ``replay``, to continue.
    """
    result = resume if resume is not None else EvolutionResult(success=False)
    while not optimizer.finished:
        genomes = optimizer.ask()
        records = Records.of(evaluate(genomes)) if len(genomes) else _empty_records()
        row = optimizer.tell(records)
        result.history.append(row)
        result.steps.append(Step(genomes, records))
        if on_iteration is not None:
            on_iteration(row, result)
    result.success = optimizer.success
    return result
