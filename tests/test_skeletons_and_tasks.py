import json
import tomllib

import mujoco
import numpy as np
import pytest

from skelevo.anthropometry import DE_LEVA, generate, to_toml
from skelevo.cli import main
from skelevo.config import load_config, parse_config
from skelevo.errors import ConfigError
from skelevo.impulses import make_plan
from skelevo.model import build_model
from skelevo.simulation import make_scene
from skelevo.skeleton import load_skeleton, parse_skeleton, shipped_skeletons, skeleton_text
from skelevo.tasks import load_task, shipped_tasks

SHIPPED_BODIES = {  # name: (stature m, mass kg, sex, neck)
    "adult-male": (1.75, 73.0, "male", False),
    "adult-female": (1.62, 58.0, "female", False),
    "adult-male-neck": (1.75, 73.0, "male", True),
}


def _close(a, b, path=""):
    """Asserts two parsed skeleton documents agree, numbers within 1 mm / 15 g / 0.2 %."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            _close(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float | int) and not isinstance(a, bool):
        assert abs(a - b) <= 0.015 + 0.002 * abs(a), f"{path}: {a} != {b}"
    else:
        assert a == b, path


def test_the_generator_at_the_males_stature_and_mass_reproduces_the_shipped_male():
    generated = tomllib.loads(to_toml(generate(1.75, 73.0, "male", name="adult-male")))
    _close(tomllib.loads(skeleton_text("adult-male")), generated)


@pytest.mark.parametrize("name", ["adult-female", "adult-male-neck"])
def test_the_other_shipped_skeletons_are_exactly_what_the_generator_writes(name):
    stature, mass, sex, neck = SHIPPED_BODIES[name]
    assert skeleton_text(name) == to_toml(generate(stature, mass, sex, name=name, neck=neck))


def test_every_shipped_skeleton_is_listed_and_names_its_feet_hips_and_head():
    assert shipped_skeletons() == sorted(SHIPPED_BODIES)
    for name in SHIPPED_BODIES:
        skeleton = load_skeleton(name)
        assert skeleton.feet == ("L-Foot", "R-Foot") and skeleton.hips == ("L-Hip", "R-Hip")
        assert skeleton.head == "Head"


@pytest.mark.parametrize("name", sorted(SHIPPED_BODIES))
def test_a_generated_body_weighs_its_mass_stands_as_tall_as_its_stature_and_has_de_levas_thighs(name, config):
    stature, mass, sex, _ = SHIPPED_BODIES[name]
    skeleton = load_skeleton(name)
    assert abs(sum(b.mass for b in skeleton.bones) - mass) < 1e-3
    thigh_share = skeleton.bone("L-UpperLeg").mass / mass
    assert abs(thigh_share - DE_LEVA[sex]["thigh"].mass_pct / 100) < 1e-3
    built = build_model(skeleton, config.physics, config.tone)
    data = mujoco.MjData(built.model)
    mujoco.mj_forward(built.model, data)
    head = built.model.geom_bodyid == built.model.body("Head").id
    top = (data.geom_xpos[head, 2] + built.model.geom_size[head, 0]).max()
    soles = data.sensordata[built.sensors.soles].reshape(-1, 3)[:, 2]
    assert abs(top - stature) < 0.005 and np.abs(soles).max() < 1e-3  # head top at stature, soles on the floor


def test_the_neck_bone_keeps_the_head_segments_mass_and_centre_of_mass():
    plain = parse_skeleton(to_toml(generate(1.75, 73.0, "male")), "generated")
    split = load_skeleton("adult-male-neck")
    assert len(split.bones) == 21 and split.bone("Head").parent == "Neck"
    head = plain.bone("Head")
    neck, skull = split.bone("Neck"), split.bone("Head")
    assert abs(neck.mass + skull.mass - head.mass) < 1e-3
    combined = (neck.mass * neck.com[2] + skull.mass * (skull.offset[2] + skull.com[2])) / (neck.mass + skull.mass)
    assert abs(combined - head.com[2]) < 1e-3


def test_a_lighter_body_gets_intervals_scaled_by_its_mass(config):
    male = make_plan(load_skeleton("adult-male"), config.forces, config.physics.timestep)
    female = make_plan(load_skeleton("adult-female"), config.forces, config.physics.timestep)
    assert np.allclose(female.alpha, male.alpha * 58.0 / 73.0) and np.allclose(female.beta, male.beta * 58.0 / 73.0)


def test_the_skeleton_command_writes_a_loadable_file_and_refuses_impossible_bodies(tmp_path, capsys):
    out = tmp_path / "small.skeleton.toml"
    assert main(["skeleton", "--stature", "1.5", "--mass", "45", "--sex", "female", "--out", str(out)]) == 0
    assert load_skeleton(str(out)).mass == 45.0
    bad = ["skeleton", "--stature", "3.5", "--mass", "45", "--sex", "female", "--out", str(tmp_path / "x.toml")]
    assert main(bad) == 2
    assert "expected 1.0-2.3 m" in capsys.readouterr().err and not (tmp_path / "x.toml").exists()
    assert main(["skeleton", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in SHIPPED_BODIES)


def test_the_shipped_tasks_are_listed_and_the_default_is_the_papers_seat_on_the_ground(capsys):
    assert {"crouch", "floor-sit", "chair", "supine", "prone"} <= set(shipped_tasks())
    assert main(["task", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(f"{name}:" in listed for name in ("crouch", "floor-sit", "chair", "supine", "prone"))
    default = parse_config(tomllib.loads(load_config().to_toml()))
    assert default.task == "floor-sit" and default == load_config(task="floor-sit")
    # the paper's start, found per body: buttocks, heels, hands down; then the crouch and the stand
    assert default.start.posture == "floor-sit" and default.start.contacts == ["buttocks", "heels", "hands"]
    assert [stage.name for stage in default.stages] == ["crouch", "stand"]
    crouch = load_config(task="crouch")  # the start skelevo first shipped, one stage
    assert not crouch.scene.seat.enabled and crouch.poses.reach == "script" and not crouch.stages
    assert crouch.start.posture == "crouch" and crouch.start.keep_given  # hand-set where it fits, else found


def test_every_shipped_task_but_the_crouch_has_solid_bodies():
    # floor-sit (the default), supine, prone and chair: the bones collide with each other;
    # the crouch keeps them off (its shipped start presses the chest into the thighs), so its
    # figures hold to the bit (docs/method.md, "Solid bodies").
    for task in ("floor-sit", "supine", "prone", "chair"):
        config = load_config(task=task)
        assert config.physics.self_collision, task
        assert parse_config(tomllib.loads(config.to_toml())).physics.self_collision  # as a run directory keeps it
        assert make_scene_model_pairs(config) > 100, task
    assert not load_config(task="crouch").physics.self_collision
    assert make_scene_model_pairs(load_config(task="crouch")) == 0


def make_scene_model_pairs(config) -> int:
    """Returns the number of bone-on-bone contact pairs of the model a config builds."""
    return build_model(load_skeleton(config.skeleton), config.physics, config.tone).model.npair


def test_a_config_file_overrides_its_task_and_a_tasks_skeleton_section_applies_to_that_skeleton_only(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('task = "chair"\n[scene.seat]\ndepth = 0.3\n')
    mine = load_config(path)
    assert mine.scene.seat.enabled and mine.scene.seat.depth == 0.3
    assert (
        load_config(path, task="crouch").scene.seat.depth == 0.3 and not load_config(task="crouch").scene.seat.enabled
    )
    section = tmp_path / "mine.task.toml"
    section.write_text("[skeleton.adult-female.poses.seated]\nroot_pitch = -5.0\n")
    female, male = load_config(task=str(section), skeleton="adult-female"), load_config(task=str(section))
    assert female.poses.seated.root_pitch == -5.0 and male.poses.seated.root_pitch == -10.0
    assert load_config(task=str(section), skeleton="adult-male-neck").poses.seated == male.poses.seated


def test_no_shipped_task_keys_anything_on_a_skeletons_name():
    for task in shipped_tasks():
        assert "skeleton" not in load_task(task)[0], task
        assert load_config(task=task, skeleton="adult-female").poses == load_config(task=task).poses


def test_the_crouch_is_kept_where_it_fits_the_body_and_found_where_it_does_not():
    """The hand-set crouch rests with feet and hands down on the male (the paper's default
    experiment, unchanged); the female's shorter arms leave her hands up and she rolls
    back, so her crouch is found for her, feet flat and hands down, and says why."""
    male = make_scene(load_config(task="crouch"))
    assert male.found_start is None
    female = make_scene(load_config(task="crouch", skeleton="adult-female"))
    assert "does not rest" in female.found_start["given_pose_rejected"]
    tol = load_config(task="crouch").fitness.ground_tolerance
    assert set(female.found_start["contacts_m"]) == {"feet", "hands"}
    assert max(female.found_start["contacts_m"].values()) <= tol


def test_an_unknown_task_or_a_task_with_foreign_keys_is_one_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="unknown task 'nope'; shipped: .*chair"):
        load_config(task="nope")
    bad = tmp_path / "bad.task.toml"
    bad.write_text("[evolutions]\npopulation = 4\n")
    with pytest.raises(ConfigError, match="unknown key 'evolutions'"):
        load_config(task=str(bad))


@pytest.mark.parametrize("body", ["adult-male", "female-1.5m-45kg"])
def test_on_the_chair_the_skeleton_rests_on_the_seat_and_only_its_feet_touch_the_floor(body, tmp_path):
    # The start is found for the body (feet flat on the floor), the seat put under its buttocks.
    if body != "adult-male":
        path = tmp_path / f"{body}.skeleton.toml"
        path.write_text(to_toml(generate(1.50, 45.0, "female", name=body)))
        body = str(path)
    scene = make_scene(load_config(task="chair", skeleton=body))
    assert scene.found_start["contacts_m"]["feet"] <= load_config().fitness.ground_tolerance
    model, data = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_setState(model, data, scene.seated_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    seat = model.geom("seat").id
    touching = {model.body(model.geom_bodyid[c.geom1 if c.geom2 == seat else c.geom2]).name
                for c in data.contact[: data.ncon] if seat in (c.geom1, c.geom2)}  # fmt: skip
    assert {"L-Hip", "R-Hip"} <= touching  # the buttocks on the seat (the forearms may rest on it too)
    feet = {model.body(model.geom_bodyid[c.geom1 if c.geom2 == 0 else c.geom2]).name
            for c in data.contact[: data.ncon] if 0 in (c.geom1, c.geom2)}  # fmt: skip
    assert feet == {"L-Foot", "R-Foot"}  # geom 0 is the floor
    assert np.abs(data.qvel).max() < load_config().physics.static_speed  # settled on it


def test_a_generated_file_with_a_broken_bone_is_refused_before_it_is_written():
    document = generate(1.7, 70.0, "male")
    document["bones"][3]["parent"] = "Tail"
    with pytest.raises(ConfigError, match="must be listed before it"):
        parse_skeleton(to_toml(document), "generated")


@pytest.mark.parametrize("task", shipped_tasks())
def test_no_task_relaxes_the_plausibility_limits_no_throw_and_no_hop(task):
    fitness = load_config(task=task).fitness
    assert fitness.max_com_rise == 0.05 and fitness.max_foot_lift == 0.10


def test_a_second_burst_has_its_own_genes_acting_on_its_own_steps():
    from skelevo.config import with_overrides

    two_bursts = {"forces": {"extra_bursts": [1.5], "burst_scales": [1.35, 1.0]}}
    config = with_overrides(load_config(task="crouch"), two_bursts, "test")
    plan = make_plan(load_skeleton(), config.forces, config.physics.timestep)
    n_active = len(config.forces.active_bones)
    assert plan.size == 2 * n_active and plan.steps.shape == (2, config.forces.chi)
    assert plan.steps[1, 0] * config.physics.timestep == pytest.approx(
        1.5 + config.forces.dt, abs=config.physics.timestep
    )
    genome = np.zeros((1, plan.size))
    genome[0, n_active] = 1.0  # the second burst's impulse on the first active bone
    assert not plan.body_impulses(genome, 0).any() and plan.body_impulses(genome, 1).sum() == pytest.approx(1.0)
    assert np.allclose(plan.beta[:n_active], 1.35 * plan.beta[n_active:])  # the first phase pushes harder


def test_the_bone_screen_keeps_at_most_the_asked_number_of_bones_left_and_right_together_and_a_plan_refuses_auto():
    from skelevo.bone_screen import screen_bones
    from skelevo.config import with_overrides

    config = with_overrides(
        load_config(task="crouch"), {"forces": {"active_bones": "auto", "auto_keep": 4, "screen_vectors": 10}}, "t"
    )
    with pytest.raises(ConfigError, match="resolved by skelevo.bone_screen"):
        make_plan(load_skeleton(), config.forces, config.physics.timestep)
    chosen, correlation, spent = screen_bones(config, np.random.default_rng(0))
    assert 1 <= len(set(chosen)) <= 4 and chosen == sorted(chosen) and set(chosen) <= set(range(1, 21))
    names = {load_skeleton().bone(i).name for i in chosen}
    assert all(n.replace("L-", "R-") in names and n.replace("R-", "L-") in names for n in names)  # pairs together
    assert spent == 10 and correlation.shape == (20,) and np.isfinite(correlation).all()


def test_an_auto_bones_run_records_what_the_screen_chose_and_spent(tmp_path):
    config = tmp_path / "small-screen.toml"
    config.write_text('task = "crouch"\n[forces]\nscreen_vectors = 10\n')
    out = tmp_path / "run"
    argv = ["run", "--auto-bones", "--config", str(config), "--max-iterations", "1", "--out", str(out)]
    main([*argv, "--threads", "2", "--no-render", "--no-export"])
    result = json.loads((out / "result.json").read_text())
    assert result["bone_screen"]["evaluations"] == 10
    assert result["bone_screen"]["active_bones"] == result["active_bones"]
    assert len(result["bone_screen"]["correlation_with_minus_psi"]) == 20  # one per bone
