"""Polish: after success, the same operators lower the help every skeleton needs, and
every skeleton keeps standing."""

import json

import numpy as np
import pytest

import skelevo
from skelevo.cli import main
from skelevo.experiment import evolve
from skelevo.polish import mutate_some, polish


@pytest.fixture(scope="module")
def standing_population(evaluator, config):
    result = evolve(evaluator, config)
    assert result.success
    last = result.history[-1]
    return last.forces, last.skeletons["impulse_bw"]


def test_polish_never_lets_a_skeleton_fall_nor_need_more_help(evaluator, standing_population):
    population, impulse = standing_population
    polished = polish(evaluator, evaluator.plan, population, impulse, 3, 0.3, 3, np.random.default_rng(0))
    again = evaluator(polished.population)
    assert again.standing.all()
    assert np.array_equal(again.impulse_bw, polished.impulse)
    assert np.all(polished.impulse <= impulse)
    assert polished.impulse[polished.best] == polished.impulse.min() <= impulse.min()
    assert polished.evaluations == 3 * (len(population) - 1)


def test_a_polished_run_records_what_changed_and_exports_the_polished_best(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--task", "crouch", "--polish", "3", "--threads", "2", "--no-render", "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    polished = result["polish"]
    assert polished["iterations"] == 3 and polished["evaluations"] == 27
    before = polished["before"]["best"]["realism"]["impulse_bw"]
    assert result["best"]["polished"] and result["best"]["realism"]["impulse_bw"] < before
    motion = skelevo.replay(out)
    assert motion.standing
    assert np.allclose(motion.forces, result["best"]["forces_Ns"])
    assert "polish: 3 iterations, 27 evaluations" in capsys.readouterr().out

    again = tmp_path / "again"  # the same command again: the same polish
    main(
        [
            "run",
            "--task",
            "crouch",
            "--polish",
            "3",
            "--threads",
            "1",
            "--no-render",
            "--no-export",
            "--out",
            str(again),
        ]
    )
    second = json.loads((again / "result.json").read_text())
    assert second["polish"] == polished and second["best"] == result["best"]


def test_a_polish_clone_moves_only_the_genes_it_was_asked_to():
    parent = np.linspace(1.0, 2.0, 11)
    clones = mutate_some(np.random.default_rng(0), parent, 50, np.full(11, 0.5), 3)
    assert clones.shape == (50, 11)
    assert np.all(np.count_nonzero(clones != parent, axis=1) == 3)
    assert np.all(
        np.count_nonzero(mutate_some(np.random.default_rng(0), parent, 5, np.full(11, 0.5), 11) != parent, axis=1) == 11
    )


def test_polish_with_a_slide_weight_ranks_by_impulse_plus_slide_and_keeps_every_skeleton_standing(
    measuring_evaluator, standing_population
):
    evaluator = measuring_evaluator  # the same physics as the population's, its slide measured
    population, impulse = standing_population
    slide = evaluator(population).foot_slide
    weight = 2.0  # x body weight x 1 s per metre of the worse foot's slide
    rng = np.random.default_rng(0)
    weighted, measured = {"foot_slide": weight}, {"foot_slide": slide}
    polished = polish(evaluator, evaluator.plan, population, impulse, 3, 0.3, 3, rng, None, weighted, measured)
    again = evaluator(polished.population)
    assert again.standing.all()
    assert np.array_equal(again.foot_slide, polished.measured["foot_slide"])
    assert np.array_equal(again.impulse_bw, polished.impulse)
    need, was = polished.impulse + weight * polished.measured["foot_slide"], impulse + weight * slide
    assert np.all(need <= was) and need[polished.best] == need.min() <= was.min()  # no member's need grew
