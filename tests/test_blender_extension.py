"""skelevo inside Blender: the extension (blender/extension) built as a zip, installed and
enabled in Blender (the bpy module of .venv-blender), learning a get-up for a real rig and
keying it as an Action on the rig's own bones."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import require_tool

ROOT = Path(__file__).resolve().parent.parent
BLENDER_PYTHON = ROOT / ".venv-blender" / "bin" / "python"
FIGURE = ROOT / "tests" / "assets" / "gltf" / "RiggedFigure" / "RiggedFigure.gltf"
MIXAMO = ROOT / "tests" / "assets" / "bvh" / "test_freebvh.bvh"
SKELEVO = Path(sys.executable).parent / "skelevo"
SEED = 0  # the Khronos figure stands up from the chair in 6 iterations with it (docs/benchmarks.md, "Your character")


def _module(name: str):
    """One of the extension's bpy-free modules, loaded from its file."""
    spec = importlib.util.spec_from_file_location(
        f"skelevo_blender_{name}", ROOT / "blender" / "extension" / f"{name}.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _in_blender(tmp_path_factory, rig: Path, seed: int) -> dict:
    """Runs tests/blender_extension.py on a rig in Blender with the extension built and
    installed in a private Blender user folder; returns its report."""
    require_tool("Blender as a Python module", BLENDER_PYTHON.is_file(), "make blender (.venv-blender, PyPI bpy)")
    require_tool("the third-party rigs", rig.is_file(), "make assets")
    tmp = tmp_path_factory.mktemp("blender")
    build = subprocess.run(
        [sys.executable, ROOT / "blender" / "build.py", tmp], capture_output=True, text=True, check=True
    )
    home = tmp / "blender-home"  # Blender's user folders: the extension installs here, not in ~/.config
    home.mkdir()
    args = [BLENDER_PYTHON, ROOT / "tests" / "blender_extension.py", build.stdout.strip(), rig, SKELEVO, tmp / "runs"]
    done = subprocess.run(
        [*map(str, args), str(seed)],
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(os.environ, BLENDER_USER_RESOURCES=str(home)),
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("BLENDER-REPORT ")]
    assert done.returncode == 0 and lines, (done.stdout[-3000:], done.stderr[-3000:])
    return json.loads(lines[-1].removeprefix("BLENDER-REPORT "))


@pytest.fixture(scope="module")
def blender_report(tmp_path_factory) -> dict:
    return _in_blender(tmp_path_factory, FIGURE, SEED)


def test_the_zip_installs_and_enables_as_a_blender_extension(blender_report):
    assert blender_report["installed"] == ["FINISHED"]
    assert blender_report["module"] == "bl_ext.user_default.skelevo"


def test_learn_motion_keys_a_new_action_on_every_mapped_bone_of_the_rig(blender_report):
    action = blender_report["action"]
    assert blender_report["learn"]["result"] == ["FINISHED"], blender_report["learn"]
    assert action["name"] == f"chair-seed{SEED}"
    assert action["frames"][0] == 10  # from the scene's current frame
    assert set(action["mapped"].values()) <= set(action["keyed_bones"])
    assert len(action["mapped"]) >= 15  # the limbs, hips, chest and head


def test_detect_bones_shows_the_map_that_the_run_then_uses(blender_report):
    detected = blender_report["detected"]
    assert blender_report["run_map"] == detected
    assert {"Head", "Spine1", "Spine3", "L-Foot", "R-Foot", "L-Hand", "R-Hand"} <= set(detected)


def test_at_the_last_frame_the_rig_stands_head_high_and_feet_on_the_floor(blender_report):
    rest, last, mapped = blender_report["rest"], blender_report["last"], blender_report["action"]["mapped"]
    head = mapped["Head"]
    assert last[head][2] >= 0.85 * rest[head][2]
    for foot in (mapped["L-Foot"], mapped["R-Foot"]):
        assert abs(last[foot][2] - rest[foot][2]) <= 0.02  # metres: the ankle at its standing height


def test_the_action_is_the_motion_skelevo_run_and_export_onto_give_for_that_rig(blender_report):
    cli = blender_report["cli"]
    frames = blender_report["action"]["frames"]
    assert cli["frames"] == frames[1] - frames[0] + 1
    assert cli["worst_joint_distance_m"] <= 1e-3  # every mapped joint, every frame


def test_cancel_midway_stops_skelevo_and_leaves_the_scene_as_it_was(blender_report):
    assert blender_report["cancelled_at"]["step"] == "learning"
    assert blender_report["cancelled_at"]["iteration"] >= 1
    assert blender_report["cancelled_process_ended"]
    assert blender_report["scene_unchanged"]


def test_no_skelevo_or_an_armature_without_bones_is_refused_before_anything_is_written(blender_report):
    refused = blender_report["refused"]
    assert (
        refused["no skelevo"]
        == "Error: skelevo not found: install it (README, 'skelevo inside Blender') or set its path in the preferences"
    )
    assert refused["no bones"] == "Error: Bare: the armature has no bones"
    assert blender_report["refused_wrote_nothing"]
    assert blender_report["refused_scene_unchanged"]


def test_an_armature_alone_from_a_bvh_learns_with_a_stand_in_skin_that_leaves_no_trace(tmp_path_factory):
    report = _in_blender(tmp_path_factory, MIXAMO, 1)  # Blender's import of the Mixamo-named BVH, centimetres
    assert report["learn"]["result"] == ["FINISHED"] and "every skeleton stands" in report["learn"]["status"]
    assert report["stand_in_removed"]
    assert report["panel_map"] == report["action"]["mapped"]  # learned without Detect: the panel shows the map used
    rest, last, mapped, floor = report["rest"], report["last"], report["action"]["mapped"], report["floor"]
    head = mapped["Head"]
    assert last[head][2] - floor >= 0.85 * (rest[head][2] - floor)
    for foot in (mapped["L-Foot"], mapped["R-Foot"]):
        assert abs(last[foot][2] - rest[foot][2]) * report["metres_per_unit"] <= 0.02  # the ankle's height, m


def test_progress_reads_the_iteration_table_skelevo_run_prints(tmp_path):
    pipeline = _module("pipeline")
    out = tmp_path / "run"
    done = subprocess.run(
        [SKELEVO, "run", "--task", "crouch", "--out", out, "--no-render", "--no-export"], capture_output=True, text=True
    )
    progress = pipeline.Progress(step="learning")
    for line in done.stdout.splitlines():
        progress.read(line)
    result = json.loads((out / "result.json").read_text())
    last = result["history"][-1]
    assert progress.iteration == result["iterations"] == len(result["history"])
    assert (progress.standing, progress.population) == (sum(last["standing"]), 10)
    assert progress.best_psi == pytest.approx(min(last["fitness"]), abs=1e-4)
    assert progress.summary().startswith(f"iteration {progress.iteration}: 10/10 stand")


def test_progress_of_a_staged_task_names_the_stage_and_its_own_iteration(tmp_path):
    pipeline = _module("pipeline")
    config = tmp_path / "quick.toml"
    config.write_text('task = "supine"\nseed = 0\nthreads = 1\n[evolution]\npopulation = 6\nmax_iterations = 4\n')
    out = tmp_path / "run"
    done = subprocess.run(
        [SKELEVO, "run", "--config", config, "--out", out, "--no-render", "--no-export"], capture_output=True, text=True
    )
    progress = pipeline.Progress(step="learning")
    for line in done.stdout.splitlines():
        progress.read(line)
    stages = json.loads((out / "result.json").read_text())["stages"]
    assert progress.stage == f"stage {len(stages)}/3"
    assert progress.iteration == stages[-1]["iterations"]  # the last stage's table, counted from 1
    assert progress.summary().startswith(f"stage {len(stages)}/3, iteration {progress.iteration}: ")


def test_a_failing_command_ends_the_learning_with_its_one_line_error(tmp_path):
    pipeline = _module("pipeline")
    rig = tmp_path / "missing.glb"
    learning = pipeline.Learning(pipeline.Request(skelevo=str(SKELEVO), rig=rig, task="crouch"))
    learning.wait()
    assert learning.state == "failed"
    assert learning.error.startswith("mapping bones failed:") and str(rig) in learning.error
    assert "\n" not in learning.error


def test_skelevo_is_found_from_the_preference_or_not_at_all(tmp_path):
    pipeline = _module("pipeline")
    assert pipeline.find_skelevo(str(SKELEVO)) == str(SKELEVO)
    assert pipeline.find_skelevo(str(tmp_path / "no-skelevo")) is None


def test_the_panel_offers_every_shipped_task_and_a_task_file():
    from skelevo.tasks import shipped_tasks

    offered = [identifier for identifier, _, _ in _module("pipeline").TASKS]
    assert sorted(offered[:-1]) == sorted(shipped_tasks()) and offered[-1] == "FILE"


def test_an_edited_bone_map_reaches_skelevo_as_its_map_file(tmp_path):
    pipeline = _module("pipeline")
    require_tool("the third-party rigs", FIGURE.is_file(), "make assets")
    request = pipeline.Request(skelevo=str(SKELEVO), rig=tmp_path / FIGURE.name, task="crouch")
    for part in FIGURE.parent.iterdir():  # the .gltf and its .bin, beside the files skelevo writes
        (tmp_path / part.name).write_bytes(part.read_bytes())
    detected = pipeline.read_bone_map(_skeleton(request))
    edited = dict(detected, Head="node19")  # the figure's neck joint as its head: what a user may choose
    request.bone_map = edited
    assert pipeline.read_bone_map(_skeleton(request)) == edited


def _skeleton(request) -> Path:
    done = subprocess.run(request.skeleton_command(), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return request.skeleton_file
