"""Optimizers behind one ask/tell interface over the evaluator (as in evosax and pycma).

An optimizer proposes genomes to evaluate (``ask``), is told the evaluator's record of
each (``tell``) and answers with one row of the iteration table. All randomness comes
from the ``numpy.random.Generator`` it was given, so an optimizer is a deterministic
function of its seed and of what it was told: replaying the stored ask/tell history of a
run rebuilds its exact state, which is how a run resumes (``evolution.evolve``).

``PaperOptimizer`` is §IV-V of the paper. Reading of Table II (docs/method.md): at
iteration nu the population is evaluated and ranked; the best passes unchanged; the
``clones_count(nu)`` worst (1, 1, 2, 3, ... growing with nu) are replaced by clones of
the best and mutated; the rest are the elite and pass unchanged. With
``protect_standing`` a skeleton that already stands is never replaced, so the population
only gains standing skeletons. Individuals whose forces did not change are never
simulated again: the simulation is deterministic.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from skelevo.config import EvolutionConfig
from skelevo.errors import ConfigError
from skelevo.fitness import Fitness
from skelevo.impulses import ImpulsePlan
from skelevo.operators import choose_replaced, clip, clone, clones_count, mutate, rank

PER_SKELETON = ("psi", "standing", "settled", "diverged", "peak_com", "peak_foot_lift", "impulse_bw")
"""What the evaluator records about each genome (Fitness attributes of the same names)."""


@dataclass
class Records:
    """The evaluator's record of each genome of a batch: PER_SKELETON name -> (n,), and
    a short word on each outcome (``Fitness.reason``)."""

    metrics: dict[str, np.ndarray]
    reasons: list[str]

    @classmethod
    def of(cls, fitness: Fitness) -> Records:
        """Returns the records of an evaluated batch."""
        n = len(fitness.psi)
        return cls({k: np.array(getattr(fitness, k)) for k in PER_SKELETON}, [fitness.reason(i) for i in range(n)])

    def __len__(self) -> int:
        return len(self.reasons)


@dataclass
class Iteration:
    """One row of Table II plus every skeleton's record. Indices are 0-based here.

    evaluations: genomes simulated at this iteration; diverged: how many of them diverged.
    """

    iteration: int
    best: int
    cloned: list[int]
    elite: list[int]
    skeletons: dict[str, np.ndarray]  # PER_SKELETON name -> (eta,)
    reasons: list[str]
    forces: np.ndarray  # (eta x n_active) N·s, the genomes evaluated at this iteration
    evaluations: int = 0
    diverged: int = 0

    @property
    def fitness(self) -> np.ndarray:
        """Returns Psi of every skeleton, (eta,)."""
        return self.skeletons["psi"]

    @property
    def standing(self) -> np.ndarray:
        """Returns whether each skeleton stands, (eta,) bool."""
        return self.skeletons["standing"]


class Optimizer(Protocol):
    """Proposes genomes, learns from their records; deterministic given its rng."""

    name: str
    rng: np.random.Generator
    success: bool
    """Whether the goal is met: for the paper, every skeleton of the population stands."""
    iteration: int
    """Iterations told so far."""

    @property
    def finished(self) -> bool:
        """Returns whether the run is over (success or iteration limit)."""
        ...

    def ask(self) -> np.ndarray:
        """Returns the genomes to evaluate next, (k x n_active) N·s; k may be 0."""
        ...

    def tell(self, records: Records) -> Iteration:
        """Takes the records of the genomes of the last ask; returns the iteration's row."""
        ...


class PaperOptimizer:
    """§IV-V: ranking, elitism, cloning of the best over the worst, Gaussian mutation."""

    name = "paper"

    def __init__(self, plan: ImpulsePlan, config: EvolutionConfig, rng: np.random.Generator):
        self.plan, self.config, self.rng = plan, config, rng
        self.iteration = 0
        self.success = False
        self.population: np.ndarray | None = None  # (eta x n_active) N·s
        self.metrics: dict[str, np.ndarray] = {}
        self.reasons: list[str] = []
        self._best = 0
        self._replaced = np.array([], dtype=int)  # rows of the population the last ask changed
        self._candidate: np.ndarray | None = None

    @property
    def finished(self) -> bool:
        return self.success or self.iteration >= self.config.max_iterations

    def ask(self) -> np.ndarray:
        plan, eta = self.plan, self.config.population
        if self.population is None:
            self._candidate = plan.sample(self.rng, eta)
            self._replaced = np.arange(eta)
            return self._candidate
        candidate = self.population
        replaced = self._replaced
        if len(replaced):
            best_stands = self.metrics["standing"][self._best]
            sigma = (self.config.sigma if best_stands else self.config.search_sigma) * (plan.beta - plan.alpha)
            candidate = clone(self.population, self._best, replaced)
            candidate[replaced] = clip(mutate(self.rng, candidate[replaced], sigma), plan.alpha, plan.beta)
        self._candidate = candidate
        return candidate[replaced]

    def tell(self, records: Records) -> Iteration:
        replaced, eta = self._replaced, self.config.population
        if len(records) != len(replaced):
            raise ValueError(f"expected records of {len(replaced)} genomes, got {len(records)}")
        if self.population is None:
            self.metrics = {k: np.array(v) for k, v in records.metrics.items()}
            self.reasons = list(records.reasons)
        else:
            for k in PER_SKELETON:
                self.metrics[k][replaced] = records.metrics[k]
            for j, i in enumerate(replaced):
                self.reasons[i] = records.reasons[j]
        self.population = self._candidate
        self.iteration += 1
        nu = self.iteration
        fitness, standing = self.metrics["psi"], self.metrics["standing"]
        order = rank(fitness)
        self._best = best = int(order[0])
        self.success = bool(standing.all())
        if self.finished:
            chosen = np.array([], dtype=int)
        else:
            count = clones_count(nu, eta, self.config.clones_per_iteration)
            chosen = choose_replaced(order, standing, count, self.config.protect_standing)
        self._replaced = chosen
        excluded = {best, *chosen.tolist()}
        return Iteration(
            iteration=nu,
            best=best,
            cloned=[int(i) for i in chosen],
            elite=[i for i in range(eta) if i not in excluded],
            skeletons={k: v.copy() for k, v in self.metrics.items()},
            reasons=list(self.reasons),
            forces=self.population.copy(),
            evaluations=len(records),
            diverged=int(np.count_nonzero(records.metrics["diverged"])),
        )


class _ArchiveOptimizer:
    """An optimizer that asks ``population`` new genomes per iteration and keeps every
    genome it was told about. Its iteration row shows the best ``population`` genomes
    found so far, best first (nothing is cloned; all but the best are "elite"), and it
    succeeds when that many distinct genomes stand (Psi = 0)."""

    name = "archive"

    def __init__(self, plan: ImpulsePlan, config: EvolutionConfig, rng: np.random.Generator):
        self.plan, self.config, self.rng = plan, config, rng
        self.iteration = 0
        self.success = False
        self._genomes = np.zeros((0, plan.size))
        self._metrics: dict[str, np.ndarray] = {}  # PER_SKELETON name -> (archive size,), dtypes as told
        self._reasons: list[str] = []
        self._asked = np.zeros((0, plan.size))

    @property
    def finished(self) -> bool:
        return self.success or self.iteration >= self.config.max_iterations

    def ask(self) -> np.ndarray:
        self._asked = np.clip(self._propose(), self.plan.alpha, self.plan.beta)
        return self._asked

    def _propose(self) -> np.ndarray:
        raise NotImplementedError

    def tell(self, records: Records) -> Iteration:
        if len(records) != len(self._asked):
            raise ValueError(f"expected records of {len(self._asked)} genomes, got {len(records)}")
        self._learn(records)
        self._genomes = np.vstack([self._genomes, self._asked])
        self._metrics = {
            k: np.concatenate([self._metrics[k], records.metrics[k]]) if self._metrics else np.array(records.metrics[k])
            for k in PER_SKELETON
        }
        self._reasons += list(records.reasons)
        self.iteration += 1
        eta = self.config.population
        shown = rank(self._metrics["psi"])[:eta]
        self.success = len(shown) == eta and bool(self._metrics["standing"][shown].all())
        return Iteration(
            iteration=self.iteration,
            best=0,
            cloned=[],
            elite=list(range(1, len(shown))),
            skeletons={k: v[shown].copy() for k, v in self._metrics.items()},
            reasons=[self._reasons[i] for i in shown],
            forces=self._genomes[shown].copy(),
            evaluations=len(records),
            diverged=int(np.count_nonzero(records.metrics["diverged"])),
        )

    def _learn(self, records: Records) -> None:
        """Takes the records of the last ask into the search distribution (if any)."""


class RandomSearch(_ArchiveOptimizer):
    """Uniform random search over the feasible intervals: the floor any method must beat."""

    name = "random"

    def _propose(self) -> np.ndarray:
        return self.plan.sample(self.rng, self.config.population)


class CMAES(_ArchiveOptimizer):
    """CMA-ES (Hansen; pycma) on the genome scaled to [0, 1] per gene, bounded there,
    starting at the centre with sigma 0.3 and ``population`` samples per iteration.

    pycma draws its normal samples from this optimizer's generator (option ``randn``)
    and never touches numpy's global seed. A diverged skeleton (Psi = inf) is told as
    a large finite Psi, which CMA-ES only ranks.
    """

    name = "cma"
    _DIVERGED_PSI = 1e9
    _SIGMA0 = 0.3

    def __init__(self, plan: ImpulsePlan, config: EvolutionConfig, rng: np.random.Generator):
        super().__init__(plan, config, rng)
        with warnings.catch_warnings():  # pycma warns on import when matplotlib is absent
            warnings.simplefilter("ignore", UserWarning)
            try:
                import cma  # the optional dependency, only for this optimizer
            except ImportError:
                raise ConfigError("evolution.optimizer = 'cma' needs pycma: pip install 'skelevo[cma]'") from None

        options = {
            "bounds": [0.0, 1.0],
            "popsize": config.population,
            "seed": np.nan,  # do not seed numpy's global generator
            "randn": lambda *shape: rng.standard_normal(shape),
            "verbose": -9,
            "verb_log": 0,  # no outcmaes/ files
            "verb_disp": 0,
            "tolflatfitness": np.inf,  # standing genomes all score 0: keep sampling
            "tolfun": 0.0,
            "tolfunhist": 0.0,
            "tolx": 0.0,
        }
        self._es = cma.CMAEvolutionStrategy(np.full(plan.size, 0.5), self._SIGMA0, options)
        self._unit: list[np.ndarray] = []

    def _propose(self) -> np.ndarray:
        self._unit = self._es.ask()
        return self.plan.alpha + np.array(self._unit) * (self.plan.beta - self.plan.alpha)

    def _learn(self, records: Records) -> None:
        psi = np.asarray(records.metrics["psi"], dtype=float)
        self._es.tell(self._unit, np.where(np.isfinite(psi), psi, self._DIVERGED_PSI).tolist())


OPTIMIZERS = {"paper": PaperOptimizer, "cma": CMAES, "random": RandomSearch}


def make_optimizer(plan: ImpulsePlan, config: EvolutionConfig, rng: np.random.Generator) -> Optimizer:
    """Returns a fresh optimizer of the kind ``config.optimizer`` names."""
    return OPTIMIZERS[config.optimizer](plan, config, rng)
