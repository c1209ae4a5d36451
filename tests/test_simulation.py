import numpy as np
import pytest

from skelevo.errors import ConfigError
from skelevo.evaluator import evaluate
from skelevo.simulation import CONTROL_SPEC, Simulator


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


def _spread(config):
    from skelevo.config import with_overrides

    return with_overrides(config, {"forces": {"spread": True}}, "test")


def test_a_spread_burst_is_one_steady_force_over_its_span_with_the_same_total_impulse(config):
    from skelevo.impulses import make_plan
    from skelevo.skeleton import load_skeleton

    spread = _spread(config)
    h, forces = spread.physics.timestep, spread.forces
    plan = make_plan(load_skeleton(), spread.forces, h)
    genome = plan.sample(np.random.default_rng(9), 1)
    steps = plan.force_steps[0]
    assert steps[0] * h == forces.tau and len(steps) * h == np.float64(forces.chi * forces.dt)  # [tau, tau + chi dt)
    force = plan.step_forces(genome, 0, h)
    assert np.allclose(force * len(steps) * h, forces.chi * plan.body_impulses(genome, 0))
    pulses = make_plan(load_skeleton(), config.forces, h)
    assert np.array_equal(pulses.force_steps[0], pulses.steps[0])  # the paper's: one step per impulse


def test_a_spread_burst_loads_the_feet_steadily_and_shakes_the_joints_less_than_its_kicks(config):
    """One genome's first second, simulated step by step: the floor's push on the feet
    (x body weight) after each kick drops and comes back; a steady force of the same
    impulse lifts the body as much without shaking it."""
    import mujoco

    from skelevo.evaluator import Evaluator
    from skelevo.realism import measure

    genome = np.full((1, len(config.forces.active_bones)), 1.5)
    lifted, flicker, shaking = {}, {}, {}
    for name, cfg in (("kicks", config), ("spread", _spread(config))):
        with Evaluator(cfg, threads=1) as ev:
            scene, model = ev.scene, ev.scene.model
            data = mujoco.MjData(model)
            mujoco.mj_setState(model, data, scene.seated_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
            feet = {model.body(f).id for f in scene.built.skeleton.feet}
            weight, push, force = model.body_subtreemass[1] * 9.81, [], np.zeros(6)
            states = [scene.seated_state]
            for control in scene.window_controls(genome, scene.window_steps)[0]:
                mujoco.mj_setState(model, data, control, CONTROL_SPEC)
                mujoco.mj_step(model, data)
                total = 0.0
                for i in range(data.ncon):
                    if feet & {model.geom_bodyid[data.contact[i].geom1], model.geom_bodyid[data.contact[i].geom2]}:
                        mujoco.mj_contactForce(model, data, i, force)
                        total += force[0]
                push.append(total / weight)
                states.append(np.zeros(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
                mujoco.mj_getState(model, data, states[-1], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            burst = np.array(push[int(0.2 / scene.timestep) : int(1.0 / scene.timestep)])
            lifted[name] = 1 - burst.mean()  # the share of the weight the feet do not carry
            flicker[name] = np.abs(np.diff(burst)).mean()
            shaking[name] = measure(scene, np.array(states), genome[0]).jitter_rad_s2
    assert abs(lifted["spread"] - lifted["kicks"]) < 0.05  # the same help on average
    assert flicker["spread"] < 0.5 * flicker["kicks"]
    assert shaking["spread"] < 0.2 * shaking["kicks"]


def _with_knee_torques(config, interval=(-150.0, 0.0)):
    from skelevo.config import with_overrides

    return with_overrides(config, {"forces": {"torques": {"Knee:0": list(interval)}}}, "test")


def test_a_torque_gene_adds_its_half_sine_to_both_knees_drives_and_no_external_force(config):
    """A torque gene moves each knee drive's target by torque / kp over the burst's span,
    so the servo adds that torque; the impulses and the help they count are unchanged."""
    from skelevo.evaluator import Evaluator

    with Evaluator(_with_knee_torques(config), threads=1) as ev:
        scene, plan, model = ev.scene, ev.plan, ev.scene.model
        assert plan.size == plan.impulse_genes + 1 and plan.torque_hinges == (("L-Knee:0", "R-Knee:0"),)
        genome = plan.sample(np.random.default_rng(3), 1)
        genome[0, -1] = -120.0  # N·m of knee extension at the peak
        plain = genome.copy()
        plain[0, -1] = 0.0
        moved = (
            scene.window_controls(genome, scene.window_steps)[0] - scene.window_controls(plain, scene.window_steps)[0]
        )
        assert np.all(moved[:, model.nu :] == 0)  # no external force from a torque
        knees = [model.actuator(h).id for h in ("L-Knee:0", "R-Knee:0")]
        others = np.setdiff1d(np.arange(model.nu), knees)
        assert np.all(moved[:, others] == 0)
        torque = moved[:, knees] * model.actuator_gainprm[knees, 0]  # N·m added to each drive
        span = plan.span_steps[0]
        assert np.allclose(torque[:, 0], torque[:, 1])  # both sides alike
        assert np.all(torque[span] < 0) and np.all(torque[span[-1] + 1 :] == 0)
        assert np.isclose(torque.min(), -120.0, rtol=1e-3) and abs(torque[span[0], 0]) < 2.0  # a half sine
        assert ev(genome).impulse_bw[0] == ev(plain).impulse_bw[0] == plan.external_impulse(plain)[0] / (73.0 * 9.81)


def test_knee_extension_torques_straighten_the_legs_sooner(config):
    """The same impulses with the knees driven to extend: the knees open faster during the
    burst than with the tone alone (the drives' whole torque stays within strength)."""
    from skelevo.evaluator import Evaluator

    with Evaluator(_with_knee_torques(config), threads=1) as ev:
        knee = ev.scene.built.hinge_qpos["L-Knee"][0]
        genome = np.zeros((2, ev.plan.size))
        genome[1, -1] = -150.0
        outcome = ev.simulator.run(genome, keep_trajectory=True)
        mid = int(0.5 / ev.scene.timestep)  # halfway through the 1 s burst
        angles = [trajectory[mid, 1 + knee] for trajectory in outcome.trajectory]  # state column 0 is the time
    assert angles[1] < angles[0] - np.radians(5)


def test_a_torque_on_a_joint_the_body_lacks_is_one_line_naming_the_key(config):
    from skelevo.impulses import make_plan
    from skelevo.skeleton import load_skeleton

    with pytest.raises(ConfigError, match=r"forces\.torques\.Tail:0: expected <joint>:<dof>"):
        make_plan(load_skeleton(), config.forces.model_copy(update={"torques": {"Tail:0": (0, 1)}}), 0.004)
    with pytest.raises(ConfigError, match=r"forces\.torques\.Knee:1: Knee has dofs 0..0"):
        make_plan(load_skeleton(), config.forces.model_copy(update={"torques": {"Knee:1": (0, 1)}}), 0.004)
