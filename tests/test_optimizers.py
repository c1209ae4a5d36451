"""Every optimizer behind the ask/tell interface is a deterministic function of its seed
and of what it was told: replaying a run's history rebuilds it exactly, so a resumed run
continues as if it had never stopped."""

import numpy as np
import pytest

from skelevo.config import with_overrides
from skelevo.evaluator import Evaluator
from skelevo.evolution import evolve, replay
from skelevo.optimizers import OPTIMIZERS, make_optimizer

SMALL = {
    "threads": 2,
    "physics": {"static_time": 1.0, "max_time": 4.0},
    "poses": {"script_time": 0.4},
    "evolution": {"population": 4, "max_iterations": 4},
}


@pytest.fixture(scope="module")
def small(config):
    """A cheap experiment (4 skeletons, 4 iterations) and its evaluator."""
    small = with_overrides(config, SMALL, "test")
    with Evaluator(small) as evaluator:
        yield small, evaluator


def _optimizer(small, name, seed=3, **evolution):
    config, evaluator = small
    evolution = config.evolution.model_copy(update={"optimizer": name, **evolution})
    return make_optimizer(evaluator.plan, evolution, np.random.default_rng(seed))


@pytest.fixture(scope="module")
def runs(small):
    """One whole run of each optimizer: name -> EvolutionResult."""
    return {name: evolve(small[1], _optimizer(small, name)) for name in OPTIMIZERS}


@pytest.mark.parametrize("name", sorted(OPTIMIZERS))
def test_replaying_a_run_history_continues_it_exactly(small, runs, name):
    whole = runs[name]
    assert whole.iterations == 4 or whole.success
    fresh = _optimizer(small, name)
    resumed = evolve(small[1], fresh, resume=replay(fresh, whole.steps[:2]))
    assert len(resumed.history) == len(whole.history)
    for a, b in zip(resumed.history, whole.history, strict=True):
        assert np.array_equal(a.forces, b.forces) and np.array_equal(a.fitness, b.fitness)
        assert (a.best, a.cloned, a.elite) == (b.best, b.cloned, b.elite)


@pytest.mark.parametrize("name", sorted(OPTIMIZERS))
def test_an_optimizer_asks_only_for_feasible_forces_and_counts_every_evaluation(small, runs, name):
    result, plan = runs[name], small[1].plan
    for step in result.steps:
        assert np.all(step.genomes >= plan.alpha) and np.all(step.genomes <= plan.beta)
    assert result.evaluations == sum(row.evaluations for row in result.history)
    for row in result.history:  # the population shown: eta skeletons, the best among them
        assert len(row.fitness) == 4 and row.fitness[row.best] == row.fitness.min()
        assert row.standing.dtype == bool and row.skeletons["diverged"].dtype == bool


@pytest.mark.parametrize("name", ["cma", "random"])
def test_cma_and_random_succeed_only_when_a_population_of_genomes_stand(runs, name):
    result = runs[name]
    last = result.history[-1]
    assert result.success == bool(last.standing.all())
    standing = sum(int(np.count_nonzero(step.records.metrics["standing"])) for step in result.steps)
    assert int(last.standing.sum()) == min(standing, 4)


def test_cma_es_leaves_numpy_global_generator_and_working_directory_alone(small, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = np.random.get_state()[1].copy()
    evolve(small[1], _optimizer(small, "cma", max_iterations=2))
    assert np.array_equal(np.random.get_state()[1], before)
    assert list(tmp_path.iterdir()) == []
