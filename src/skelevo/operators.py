"""§IV's evolutionary operators as small pure functions over genome arrays.

A population is an (eta x n_active) array of impulses in N·s; fitness is (eta,), lower
is better. Randomness comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math

import numpy as np


def rank(fitness: np.ndarray) -> np.ndarray:
    """Returns the indices sorting fitness ascending (best first); ties keep index order."""
    return np.argsort(np.asarray(fitness), kind="stable")


def clones_count(iteration: int, population: int, per_iteration: float) -> int:
    """Returns how many of the worst are replaced by clones of the best at an iteration.

    Grows with the iteration as in Table II: 1, 1, 2, 3, ... (iteration - 1 from the
    second on, times ``per_iteration``), at least 1 and at most population - 1.
    """
    return int(min(population - 1, max(1, math.ceil((iteration - 1) * per_iteration))))


def choose_replaced(order: np.ndarray, standing: np.ndarray, count: int, protect_standing: bool) -> np.ndarray:
    """Returns the indices to replace: the ``count`` worst, never the best, and never a
    standing skeleton when ``protect_standing``. order: ranking from ``rank``."""
    candidates = [int(i) for i in order[::-1] if i != order[0] and not (protect_standing and standing[i])]
    return np.array(sorted(candidates[:count]), dtype=int)


def clone(population: np.ndarray, parent: int, targets: np.ndarray) -> np.ndarray:
    """Returns a copy of the population with every target row a copy of the parent's."""
    out = population.copy()
    out[targets] = population[parent]
    return out


def mutate(rng: np.random.Generator, genomes: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Returns genomes plus Gaussian white noise of standard deviation sigma per gene."""
    return genomes + rng.normal(0.0, 1.0, size=genomes.shape) * sigma


def clip(genomes: np.ndarray, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Returns genomes clipped to each gene's feasible interval [alpha, beta]."""
    return np.clip(genomes, alpha, beta)
