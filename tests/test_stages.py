"""Staged tasks: a start and stages learned one after the other, each stage starting
where the best of the one before came to rest; resumable, replayable, checked.

The runs use the shipped `supine` task (sit, crouch, stand) with a small population and
few iterations: the sit and the crouch are learned, the run ends in the stand (stage 3).
"""

import json
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image

import skelevo
from skelevo.cli import main
from skelevo.config import PARTS, PoseConfig, load_config, stage_config, with_overrides
from skelevo.errors import ConfigError
from skelevo.evaluator import Evaluator, evaluate
from skelevo.evolution import evolve
from skelevo.model import pose_qpos
from skelevo.motion import open_run
from skelevo.optimizers import make_optimizer
from skelevo.parts import resolve_parts
from skelevo.simulation import make_scene
from skelevo.skeleton import load_skeleton, skeleton_text
from skelevo.stages import checkpoint_name, next_start, rested_rows, settled_end, stage_index, stage_key_pose

QUICK_SUPINE = """\
task = "supine"
seed = 0
threads = 1
[evolution]
population = 6
max_iterations = 4
"""
AFTER_RUN_OFF = ["--no-render", "--no-export"]


def _result(run_dir):
    """Returns result.json without what may differ between runs: timings, machine, threads."""
    record = json.loads((run_dir / "result.json").read_text())
    record.pop("timings")
    record.pop("machine")
    record["config"].pop("threads")
    return record


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The quick staged config and its uninterrupted run: (config path, run directory)."""
    folder = tmp_path_factory.mktemp("staged")
    config = folder / "quick.toml"
    config.write_text(QUICK_SUPINE)
    main(["run", "--config", str(config), "--out", str(folder / "reference"), *AFTER_RUN_OFF])
    return config, folder / "reference"


def test_the_supine_task_is_three_stages_each_a_whole_config():
    config = load_config(task="supine")
    assert [s.name for s in config.stages] == ["sit", "crouch", "stand"]
    sit, crouch, stand = (stage_config(config, k) for k in range(3))
    assert sit.physics.static_time == 0.25 and sit.physics.static_speed == 0.2  # it hands over nearly still
    assert sit.forces.propagation == "bone" and stand.physics.static_speed == 0.05  # the stand stands still
    assert crouch.forces.tau == 0.5 and crouch.fitness.goal.contacts == ["feet", "hands"]
    assert crouch.poses.standing.posture == "crouch"  # the key pose is found for the body
    assert stand.fitness.goal is None and stand.physics.static_time == 5.0  # the paper's B1-B3, 5 s
    assert stand.forces.propagation == "descendants"  # what a stage does not set is the task's


def test_what_the_user_sets_applies_to_every_stage_over_what_a_stage_sets():
    config = with_overrides(load_config(task="supine"), {"forces": {"tau": 0.2}}, "command line")
    assert [stage_config(config, k).forces.tau for k in range(3)] == [0.2, 0.2, 0.2]


def test_a_task_without_stages_reads_and_dumps_as_before():
    config = load_config(task="crouch")
    assert config.stages == [] and "stages" not in config.model_dump()
    assert config.model_dump()["start"] == {
        "posture": "crouch",
        "contacts": ["feet", "hands"],
        "seat": False,
        "keep_given": True,
    }


def test_parts_come_from_the_skeletons_roles_and_tree_also_for_a_file_without_hands(tmp_path):
    skeleton = load_skeleton("adult-male-neck")
    parts = resolve_parts(skeleton)
    assert set(parts) == set(PARTS)
    assert parts["knees"].bones == ("L-UpperLeg", "R-UpperLeg")  # the knee ends of the thighs (the kneecaps)
    assert parts["elbows"].bones == ("L-UpperArm", "R-UpperArm")
    assert parts["trunk"].bones == parts["back"].bones == ("Spine3",)  # the chest, not the Neck
    text = tmp_path / "old.skeleton.toml"
    text.write_text(skeleton_text("adult-male").replace('hands = ["L-Hand", "R-Hand"]\n', ""))
    assert load_skeleton(str(text)).hands == ("L-Hand", "R-Hand")


@pytest.mark.parametrize(
    "task, expected",
    [
        ("stages = []\n", "stages (line 1): a task needs at least one [[stages]] table"),
        ('[[stages]]\nname = "sit"\n[stages.goal]\ncontacts = ["wings"]\n', "stages[1].goal.contacts.0 (line 4)"),
        ('[[stages]]\nname = "up"\n[stages.goal]\nhead = { z = [1.1, 1.3] }\n', "above what any body reaches"),
        (
            '[[stages]]\nname = "up"\nkey_pose = { joints = { "L-Wing" = [1.0] } }\n',
            "bad.task.toml: stages[1].key_pose.joints (line 3): unknown joint",
        ),
        (
            '[[stages]]\nname = "up"\nkey_pose = { posture = "handstand" }\n',
            "bad.task.toml: stages[1].key_pose.posture (line 3): unknown posture 'handstand'; postures are crouch",
        ),
        (
            '[[stages]]\nname = "up"\nkey_pose = { posture = "crouch", joints = { "L-Knee" = [90.0] } }\n',
            "bad.task.toml: stages[1].key_pose (line 3): give a posture (found for the body) or joint angles, not both",
        ),
        (
            '[[stages]]\nname = "up"\nhand_over = "later"\n',
            "stages[1].hand_over (line 3): Input should be 'held' or 'at_rest'",
        ),
    ],
    ids=[
        "empty-stages",
        "unknown-contact-part",
        "head-above-stature",
        "unknown-key-pose-joint",
        "unknown-key-posture",
        "key-posture-and-joints",
        "unknown-hand-over",
    ],
)
def test_a_bad_task_file_is_one_line_naming_file_and_key_exit_two(task, expected, tmp_path, capfd):
    path = tmp_path / "bad.task.toml"
    path.write_text(task)
    status = main(["run", "--task", str(path), "--out", str(tmp_path / "run"), *AFTER_RUN_OFF])
    err = capfd.readouterr().err
    assert status == 2 and err.count("\n") == 1 and expected in err, err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("task", ["floor-sit", "supine", "prone"])
def test_the_shipped_crouch_stage_finds_its_key_pose_for_the_body_with_feet_and_hands_down(task):
    """The crouch between sitting and standing names a posture, not angles: each body gets
    the angles that put its goal's contacts down and rest there (a female's shorter arms
    need other angles than a male's)."""
    found = {}
    for body in ("adult-male", "adult-female"):
        config = load_config(task=task, skeleton=body)
        k = [s.name for s in config.stages].index("crouch")
        assert config.stages[k].key_pose.posture == "crouch" and not config.stages[k].key_pose.joints
        scene = make_scene(stage_config(config, k))
        record = scene.found_key_pose
        assert set(record["contacts_m"]) == {"feet", "hands"}
        assert max(record["contacts_m"].values()) <= stage_config(config, k).fitness.ground_tolerance
        assert record["overlap_m"] <= 0.006
        built = scene.built
        expected = pose_qpos(built, scene.key_pose.joints, 0.0)[built.actuator_of_qpos]
        assert np.array_equal(scene.standing_ctrl, expected)  # the tone's target is the found pose
        found[body] = scene.key_pose.joints
    assert found["adult-male"] != found["adult-female"]


def test_prones_stand_has_the_default_boxes_mirrored_front_to_back_as_its_body_faces_minus_x():
    """Rolled onto its back with the head where it lay, prone's body sits up and crouches
    facing -x, every other task's +x: its feet slide back toward +x, so B1-B3 reach as far
    that way as the defaults reach toward -x."""
    config = load_config(task="prone")
    stand = stage_config(config, stage_index(config, "stand")).fitness
    default = load_config(task="crouch").fitness
    for box in ("feet_box", "hips_box", "head_box"):
        mirrored, given = getattr(stand, box), getattr(default, box)
        assert mirrored.x == (-given.x[1], -given.x[0]) and mirrored.y == given.y, box
    for task in ("crouch", "floor-sit", "supine", "chair"):
        other = load_config(task=task)
        last = stage_config(other, len(other.stages) - 1).fitness if other.stages else other.fitness
        assert (last.feet_box, last.hips_box, last.head_box) == (default.feet_box, default.hips_box, default.head_box)


def test_floor_sits_stand_pushes_the_arms_from_1_5_newton_seconds_and_stands_seed_22_from_its_crouch():
    """From floor-sit's found crouch the pushes that do not throw mostly leave the body
    sitting back; with the arms' impulses from 1.5 N·s (0.5 before) seed 22, whose stand
    failed at 40 iterations before (0 of 317 genomes standing), stands every skeleton: the paper's rule, plausibility
    included (Psi 0 allows no throw and no hop)."""
    config = load_config(task="floor-sit").model_copy(update={"seed": 22})
    k = stage_index(config, "stand")
    crouch_config = stage_config(config, k - 1)
    with Evaluator(crouch_config, threads=1) as crouch:
        optimizer = make_optimizer(crouch.plan, crouch_config.evolution, np.random.default_rng([22, k - 1]))
        crouched = evolve(crouch, optimizer)
        assert crouched.success
        start = next_start(crouch, crouched)
    stand_config = stage_config(config, k)
    with Evaluator(stand_config, threads=1, start=start) as stand:
        plan = stand.plan
        skeleton = load_skeleton(config.skeleton)
        scale = skeleton.mass / stand_config.forces.reference_mass  # the intervals are per 73 kg
        for bone, alpha, beta in zip(plan.bones, plan.alpha, plan.beta, strict=True):
            expected = (0.0, 5.0) if skeleton.bones[bone - 1].name.startswith("Spine") else (1.5, 3.75)
            assert (alpha, beta) == pytest.approx((expected[0] * scale, expected[1] * scale)), bone
        optimizer = make_optimizer(plan, stand_config.evolution, np.random.default_rng([22, k]))
        stood = evolve(stand, optimizer)
    assert stood.success and stood.iterations <= stand_config.evolution.max_iterations
    last = stood.history[-1]
    assert last.standing.all() and (last.fitness == 0).all()
    assert (last.skeletons["peak_foot_lift"] <= stand_config.fitness.max_foot_lift).all()  # no hop


def test_a_stage_after_a_found_key_pose_starts_with_the_tone_holding_the_found_angles():
    config = load_config(task="floor-sit")
    with Evaluator(stage_config(config, 0), threads=1) as crouch:
        start = settled_end(crouch, np.zeros(crouch.scene.plan.size))
        assert start.key_pose == crouch.scene.key_pose and type(start.key_pose) is PoseConfig  # angles
    assert stage_key_pose(config, 0) == start.key_pose


def test_a_staged_run_records_the_key_pose_it_found(tmp_path):
    run_dir = tmp_path / "run"
    config = tmp_path / "c.toml"
    config.write_text('task = "floor-sit"\nthreads = 1\n[evolution]\npopulation = 4\nmax_iterations = 1\n')
    status = main(["run", "--config", str(config), "--out", str(run_dir), *AFTER_RUN_OFF])
    assert status in (0, 1)  # one iteration may not learn the crouch: its record is written either way
    crouch = json.loads((run_dir / "result.json").read_text())["stages"][0]
    with Evaluator(stage_config(load_config(config), 0), threads=1) as evaluator:
        assert crouch["key_pose"] == evaluator.scene.found_key_pose
    assert crouch["key_pose"]["joints_deg"]["L-Knee"] == [135.0]  # the crouch: knees fully bent


def test_the_papers_operators_seat_the_lying_skeletons_in_a_few_iterations(quick):
    sit = _result(quick[1])["stages"][0]
    assert sit["name"] == "sit" and sit["success"] and sit["iterations"] <= 4
    assert all(sit["history"][-1]["standing"])  # every skeleton reached the sit's goal


def test_a_stage_starts_where_the_best_of_the_stage_before_came_to_rest(quick):
    # The shipped sit hands over "at_rest": where its hold began, not after it.
    config_path, run_dir = quick
    config = with_overrides(load_config(config_path), {}, "test")
    assert config.stages[0].hand_over == "at_rest"
    best = np.array(_result(run_dir)["stages"][0]["best"]["forces_Ns"])
    with Evaluator(stage_config(config, 0), threads=1) as sit:
        fitness, outcome = evaluate(sit.simulator, sit.goal, best[None], keep_trajectory=True)
        held, at_rest = settled_end(sit, best), settled_end(sit, best, "at_rest")
        hold, scene = sit.scene.held_steps, sit.scene
    assert fitness.psi[0] == 0 and outcome.settled[0]
    motion = outcome.trajectory[0]
    assert hold == round(config.stages[0].hold_time / scene.timestep)
    speed = np.abs(motion[:, 1 + scene.model.nq : 1 + scene.model.nq + scene.model.nv]).max(axis=1)
    static = scene.config.physics.static_speed
    assert (speed[-hold:] < static).all() and speed[-hold - 1] >= static  # the hold: the last still run
    assert np.array_equal(held.state[1:], motion[-1, 1:])  # "held": after the hold
    assert np.array_equal(at_rest.state[1:], motion[-hold, 1:])  # "at_rest": where the hold began
    assert at_rest.state[0] == held.state[0] == 0.0  # the next stage's clock starts at 0
    assert np.array_equal(np.load(run_dir / "stage-2-start.npy"), at_rest.state)


def test_replay_of_a_staged_run_regenerates_and_checks_its_stored_stage_starts(quick, tmp_path):
    run_dir = quick[1]
    record, evaluator = open_run(run_dir, stage=1)
    with evaluator:
        assert np.array_equal(evaluator.scene.seated_state, np.load(run_dir / "stage-2-start.npy"))
    stored = _result(run_dir)["stages"][1]["history"]
    assert [row.iteration for row in record.history_of(1)] == [row["iteration"] for row in stored]
    assert [row.best + 1 for row in record.history_of(1)] == [row["best"] for row in stored]
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    for f in run_dir.iterdir():
        (damaged / f.name).write_bytes(f.read_bytes())
    start = np.load(damaged / "stage-2-start.npy")
    start[3] += 1e-9
    np.save(damaged / "stage-2-start.npy", start)
    with pytest.raises(ConfigError, match="stage-2-start.npy: differs"):
        open_run(damaged, stage=1)


def test_a_staged_run_killed_in_stage_2_resumes_to_the_uninterrupted_result(quick, tmp_path):
    config, reference = quick
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "skelevo.cli", "run", "--config", str(config), "--out", str(out), *AFTER_RUN_OFF]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not (out / checkpoint_name(1)).exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed in stage 2"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "result.json").exists()
    main(["run", "--resume", str(out), *AFTER_RUN_OFF])
    assert _result(out) == _result(reference)


def test_the_library_runs_a_staged_task_as_the_cli_does_with_every_stage_typed_in_its_record(quick, tmp_path):
    config, reference = quick
    run = skelevo.run(config, out=tmp_path / "library", render=False, export=False)
    assert _result(run.directory) == _result(reference)
    record = run.record
    # population 6, 4 iterations a stage: the sit and the crouch pass, the stand does not
    assert [s.name for s in record.stages] == ["sit", "crouch", "stand"] and record.failed_stage == "stand"
    assert record.history is record.stages[-1].history  # what replay, export and render read by default
    assert sum(s.iterations for s in record.stages) == record.iterations == run.iterations
    sit = record.stages[0]
    assert sit.success and sit.best.standing and sit.standing_at_end == record.population
    assert record.best is record.stages[-1].best
    measured = record.document["best"]["realism"]  # of the last stage's best, the end of the exported motion
    assert measured is None or measured["rise_duration_s"] >= 0


def test_a_staged_run_whose_stand_ran_out_of_iterations_goes_on_as_one_run_with_the_higher_limit(quick, tmp_path):
    config, reference = quick  # the stand fails at 4 iterations
    gone_on = tmp_path / "gone-on"
    shutil.copytree(reference, gone_on)
    run = skelevo.run(resume=gone_on, max_iterations=7, render=False, export=False)
    once = skelevo.run(config, out=tmp_path / "once", max_iterations=7, render=False, export=False)
    assert _result(run.directory) == _result(once.directory)
    assert [s.iterations for s in run.record.stages][:2] == [
        s.iterations for s in skelevo.Run.load(reference).record.stages
    ][:2]
    assert run.record.stages[-1].iterations > 4


def test_bench_realism_of_a_staged_task_measures_the_last_stages_best_as_the_run_records_it(quick):
    from skelevo.bench import realism_one

    one = realism_one(load_config(quick[0]), seed=0, threads=1)
    recorded = _result(quick[1])
    assert json.loads(json.dumps(one["realism"])) == recorded["best"]["realism"]  # as result.json holds it
    assert (one["success"], one["iterations"]) == (recorded["success"], recorded["iterations"])


def test_the_whole_get_up_is_timed_from_the_first_drive_and_goes_on_where_each_stage_came_to_rest(quick):
    from skelevo.motion import replay_members
    from skelevo.realism import measure_getup

    config, reference = quick
    sit, crouch = [replay_members(reference, [None], None, stage=k) for k in range(2)]  # each stage's best
    rested = rested_rows(sit.scene, "at_rest")  # the sit's hold after its first still step
    getup = measure_getup([(sit.scene, sit.motions[0].forces, rested), (crouch.scene, crouch.motions[0].forces, 0)])
    shown_hold = measure_getup([(sit.scene, sit.motions[0].forces, 0), (crouch.scene, crouch.motions[0].forces, 0)])
    h, hold = sit.scene.timestep, load_config(config).stages[0].hold_time
    assert rested == round(hold / h) - 1
    assert getup.duration_s == pytest.approx(sum(getup.stages_s), abs=1e-9)
    # What the hand-over at rest leaves out is the hold, every step of it still.
    assert shown_hold.duration_s - getup.duration_s == pytest.approx(rested * h, abs=1e-9)
    assert shown_hold.still_s - getup.still_s == pytest.approx(rested * h, abs=1e-9)
    assert shown_hold.stages_s[1] == getup.stages_s[1]
    sit_alone = measure_getup([(sit.scene, sit.motions[0].forces, rested)])
    assert sit_alone.duration_s < getup.duration_s  # the crouch goes on from where the sit came to rest


def test_a_staged_run_that_stands_records_its_whole_get_up_and_polishes_its_last_stage(tmp_path):
    from skelevo.motion import replay_pairs, staged_motion

    config = skelevo.load_config(task="floor-sit", seed=1, threads=1, polish=2)  # crouch in 5 iterations, stand in 7
    run = skelevo.run(config, out=tmp_path / "run", render=False, export=False)
    best = run.record.document["best"]
    assert run.record.success and set(best["getup"]) == {"duration_s", "still_s", "stages_s"}
    assert best["getup"]["stages_s"][-1] >= best["realism"]["rise_duration_s"] - 0.05  # the stand is the last part
    assert best["getup"]["duration_s"] > best["realism"]["rise_duration_s"] + 1.0  # the crouch comes first
    # The polish ran among the stand's population: its best needs less help and still stands
    # from the stand's own start, and it is the stand the whole motion (the exports) ends in.
    polished = run.record.polished
    assert best["polished"] and polished.total_impulse < run.record.stages[1].best.total_impulse
    assert np.array_equal(run.record.member(stage=1).forces, polished.forces)
    assert not np.array_equal(run.record.stages[1].best.forces, polished.forces)  # the stand's evolved best
    [again] = replay_pairs(run.directory, [(None, None)]).motions
    assert again.standing and np.array_equal(again.forces, polished.forces)
    motion, _ = staged_motion(run.directory)
    assert np.array_equal(motion.forces[-polished.forces.size :], polished.forces)


def test_each_stage_screens_its_own_bones_at_its_start_and_a_resumed_run_reads_them_back(tmp_path):
    config = skelevo.load_config(task="supine", seed=1, threads=1, population=6, max_iterations=4,
                                 active_bones="auto", screen_vectors=20)  # fmt: skip
    said = []
    first = skelevo.run(config, out=tmp_path / "run", render=False, export=False, on_message=said.append)
    screens = [line for line in said if line.startswith("bone screen:")]
    assert len(screens) == len(first.record.stages) >= 2  # the sit passed, so the crouch screened at its start
    for k, stage in enumerate(first.record.stages):
        chosen = json.loads((first.directory / f"stage-{k + 1}.bone-screen.json").read_text())
        assert chosen["evaluations"] == 20 and tuple(chosen["active_bones"]) == stage.active_bones
    assert first.record.stages[0].active_bones != first.record.stages[1].active_bones  # each its own
    from skelevo.motion import replay_members

    [again] = replay_members(first.directory, [None], None, stage=1).motions  # with the bones the stage chose
    assert again.fitness == first.record.stages[1].best.fitness
    recorded = _result(first.directory)
    (first.directory / "result.json").unlink()  # as if killed after the last checkpoint
    said.clear()
    resumed = skelevo.run(resume=first.directory, render=False, export=False, on_message=said.append)
    assert not [line for line in said if line.startswith("bone screen:")]  # read back, not screened again
    assert _result(resumed.directory) == recorded


def test_a_staged_run_of_the_library_names_its_arguments_not_flags(quick, tmp_path):
    with pytest.raises(ConfigError) as error:  # refused before anything is written
        skelevo.run(quick[0], out=tmp_path / "ray", workers=2, render=False, export=False)
    assert error.value.field == "workers" and "--" not in str(error.value) and not (tmp_path / "ray").exists()
    with pytest.raises(ConfigError) as error:
        skelevo.replay(quick[1], member=0)
    assert error.value.field == "member"
    with pytest.raises(ConfigError) as error:
        stage_index(load_config(task="supine"), "lie")
    assert (
        error.value.field == "stage"
        and str(error.value) == "stage lie: the task's stages are 1..3 or sit, crouch, stand"
    )


def test_evaluate_measures_one_stage_from_its_start(quick, tmp_path, capsys):
    out = tmp_path / "crouch.json"
    assert main(["evaluate", "--task", "supine", "--stage", "crouch", "--from", str(quick[1]),
                 "--random", "3", "--threads", "1", "--out", str(out)]) == 0  # fmt: skip
    report = json.loads(out.read_text())
    assert report["summary"]["stage"] == "crouch" and not report["summary"]["zero_stands"]


def test_a_staged_run_renders_every_stage_and_exports_the_whole_motion(quick, tmp_path):
    from conftest import require_tool

    from skelevo.exports import export_motion
    from skelevo.motion import replay, replay_members
    from skelevo.render import NoOpenGL, probe_gl, render_run
    from skelevo.view3d import view_data

    copy = tmp_path / "copy"
    copy.mkdir()
    for f in quick[1].iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    motion = replay(copy)  # the stages' best motions in sequence, each until it hands over
    stages = [replay_members(copy, [None], stage=k) for k in range(len(_result(copy)["stages"]))]
    shown = [s.motions[0].qpos[: len(s.motions[0].qpos) - rested_rows(s.scene, "at_rest")] for s in stages[:-1]]
    assert np.array_equal(motion.qpos, np.vstack([*shown, stages[-1].motions[0].qpos]))  # each until its hold began
    for k, before in enumerate(shown):
        # stage k + 2 begins one physics step after where stage k + 1's best came to rest: its last row shown
        after = stages[k + 1].motions[0].qpos
        assert np.array_equal(np.load(copy / f"stage-{k + 2}-start.npy")[1 : 1 + after.shape[1]], before[-1])
        assert np.abs(after[0] - before[-1]).max() < 0.01
    done = export_motion(copy)
    assert done.frames == len(np.arange(0, (len(motion.qpos) - 1) * motion.timestep + 1e-9, 1 / 30))
    # the report's 3D view: the last stage's populations (with its goal's regions) and the whole motion
    view = view_data(copy)
    last = _result(copy)["stages"][-1]
    assert [c["name"] for c in view["choices"][:-1]] == [
        f"iteration {i}: the population" for i in range(1, last["iterations"] + 1)
    ]
    goal = replay_members(copy, [None]).goal
    assert len(view["choices"][0]["boxes"]) == len(goal.boxes) * len(last["history"][0]["skeletons"])
    try:
        probe_gl()
    except NoOpenGL:
        require_tool("OpenGL", False, "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0")
    rendered = render_run(copy, width=96, fps=4.0, hold=0.25, threads=1)
    iterations = sum(s["iterations"] for s in _result(copy)["stages"])
    assert len(rendered.frames_per_iteration) == iterations
    strip = np.asarray(Image.open(copy / "filmstrip.png"))
    assert strip.shape[0] == iterations * rendered.height
    alone = [(copy / name).read_bytes() for name in ("run.mp4", "filmstrip.png")]
    render_run(copy, width=96, fps=4.0, hold=0.25, threads=1, workers=2)  # the stages' frames shared by two processes
    assert [(copy / name).read_bytes() for name in ("run.mp4", "filmstrip.png")] == alone


def test_the_crouch_runs_as_the_default_experiment_did_before_stages_existed(tmp_path):
    # Seed 0 of the crouch, the default experiment until floor-sit, measured on this code
    # before the stages were added: every skeleton stands after 7 iterations and 21 evaluations.
    out = tmp_path / "default"
    assert main(["run", "--task", "crouch", "--seed", "0", "--threads", "1", "--out", str(out), *AFTER_RUN_OFF]) == 0
    record = json.loads((out / "result.json").read_text())
    assert (record["iterations"], record["evaluations"]) == (7, 21)
    assert "stages" not in record and "stages" not in record["config"]
    assert not list(out.glob("stage-*"))


def _state_of(scene, qpos):
    """Returns the mjSTATE_FULLPHYSICS of a body at rest in the pose qpos, (1 x nstate)."""
    import mujoco

    data = mujoco.MjData(scene.model)
    data.qpos[:] = qpos
    state = np.empty(mujoco.mj_stateSize(scene.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(scene.model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return state[None]


def test_a_stage_goal_scores_the_distance_to_each_region_and_the_height_of_each_contact():
    from skelevo.fitness import make_goal, stage_distances
    from skelevo.model import pose_qpos

    config = load_config(task="supine")
    with Evaluator(config, threads=1) as sit:  # a staged config's evaluator is its first stage's
        scene, goal = sit.scene, sit.goal
        standing = pose_qpos(scene.built, {})  # upright, feet flat on the floor
        goal.reader.pose(standing)
        hips_z, head_z = goal.reader.points("hips")[0, 2], goal.reader.points("head")[0, 2]
        regions, contacts = stage_distances(scene, goal, _state_of(scene, standing))
        # the head is inside its region (>= 0.37 x stature); the hips are far above theirs
        assert head_z > 0.37 * scene.built.skeleton.stature
        assert regions[0] == pytest.approx(hips_z - 0.214 * scene.built.standing_hip_height)
        assert contacts[0] == 0  # the sit asks for no contact
    with Evaluator(stage_config(config, 1), threads=1) as crouch:  # its goal; no matter where it starts
        crouch_goal = make_goal(crouch.scene)
    _, contacts = stage_distances(scene, crouch_goal, _state_of(scene, standing))
    crouch_goal.reader.pose(standing)
    hands = crouch_goal.reader.floor_gaps("hands").max()
    assert crouch_goal.reader.floor_gaps("feet").max() == pytest.approx(0, abs=1e-6)  # flat feet touch
    tol = stage_config(config, 1).fitness.ground_tolerance
    assert contacts[0] == pytest.approx(hands - tol)  # only the hands hanging at the sides count


def test_a_staged_run_keeps_each_stages_motions_so_its_exports_simulate_nothing_again(tmp_path, simulated):
    import shutil

    config = skelevo.load_config(task="supine", seed=0, threads=1, population=6, max_iterations=4)
    run = skelevo.run(config, out=tmp_path / "run", render=False)
    assert len(run.record.stages) >= 2 and sum(simulated) == 0  # every stage's motions were kept
    alone = shutil.copytree(run.directory, tmp_path / "alone")
    for name in ("best.bvh", "best.glb"):
        (alone / name).unlink()
    skelevo.export(alone)  # simulated afresh from the run directory
    assert sum(simulated) > 0
    for name in ("best.bvh", "best.glb"):
        assert (alone / name).read_bytes() == (run.directory / name).read_bytes(), name
