import numpy as np

from skelevo.evaluator import evaluate
from skelevo.simulation import Simulator


def test_zero_force_does_not_stand_anybody_up(evaluator):
    fit = evaluator(np.zeros((1, evaluator.plan.size)))
    assert not fit.standing[0]
    assert fit.final_com[0] < 0.6  # still on the floor


def test_the_simulation_is_deterministic(evaluator):
    genomes = evaluator.plan.sample(np.random.default_rng(5), 3)
    first, second = evaluator.simulator.run(genomes), evaluator.simulator.run(genomes)
    assert np.array_equal(first.final_sensors, second.final_sensors)
    assert np.array_equal(first.end_time, second.end_time)


def test_a_skeleton_moves_the_same_alone_or_in_a_batch_and_at_any_thread_count(evaluator):
    genomes = evaluator.plan.sample(np.random.default_rng(6), 4)
    batch = evaluator.simulator.run(genomes)
    with Simulator(evaluator.scene, threads=1) as single:
        alone = single.run(genomes[2:3])
    assert np.array_equal(batch.final_sensors[2], alone.final_sensors[0])
    assert batch.peak_com[2] == alone.peak_com[0]


def test_the_burst_delivers_chi_times_each_impulse_as_vertical_force(evaluator):
    scene = evaluator.scene
    genome = evaluator.plan.sample(np.random.default_rng(7), 1)
    controls = scene.window_controls(genome, scene.window_steps)
    model = scene.model
    xfrc = controls[0, :, model.nu :].reshape(-1, model.nbody, 6)
    delivered = xfrc[:, :, 2].sum() * scene.timestep
    assert np.isclose(delivered, scene.config.forces.chi * genome.sum())
    assert np.all(xfrc[:, :, [0, 1, 3, 4, 5]] == 0)  # vertical only, no torque
    assert np.all(xfrc[:, :, 2] >= 0)  # upwards


def test_impulses_shared_over_descendants_add_up_to_the_gene(evaluator):
    plan = evaluator.plan
    assert np.allclose(plan.distribution.sum(axis=1), 1.0)
    if evaluator.scene.config.forces.propagation == "descendants":
        spine1 = plan.bones.index(1)
        masses = np.array([b.mass for b in evaluator.scene.built.skeleton.bones])
        assert np.allclose(plan.distribution[spine1], masses / masses.sum())


def test_every_skeleton_stops_once_static_for_the_required_time_or_at_the_cap(evaluator):
    cfg = evaluator.scene.config.physics
    outcome = evaluator.simulator.run(evaluator.plan.sample(np.random.default_rng(8), 3))
    assert np.all(outcome.end_time <= cfg.max_time + cfg.chunk_time)
    assert np.all(outcome.end_time[outcome.settled] >= cfg.static_time)


def test_total_impulse_is_reported_as_a_multiple_of_body_weight_times_one_second(evaluator):
    genome = np.full((1, evaluator.plan.size), 2.0)
    fit, _ = evaluate(evaluator.simulator, evaluator.goal, genome)
    expected = evaluator.scene.config.forces.chi * 2.0 * evaluator.plan.size / (73.0 * 9.81)
    assert np.isclose(fit.impulse_bw[0], expected)


def test_impulses_of_three_body_weights_throw_the_body_and_never_count(evaluator):
    genome = np.full((1, evaluator.plan.size), 10.0)  # 20 x 11 x 10 N·s = 3 x body weight x 1 s
    fit = evaluator(genome)
    assert fit.impulse_bw[0] > 2.9
    assert fit.peak_com[0] > 2.0 or fit.diverged[0]  # thrown metres up
    assert not fit.standing[0] and fit.psi[0] > 1.0
