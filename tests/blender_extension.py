"""Blender's side of tests/test_blender_extension.py: installs and enables the extension zip,
imports a rig with Blender's glTF importer, cancels one learning midway, learns the
default task with the panel's operator, then replays the same rig, task and seed with the
skelevo command line (`skeleton --from`, `run`, `export --onto`) and reads its glb with
Blender's importer. Prints one JSON report (Blender world, Z up, metres).

    .venv-blender/bin/python tests/blender_extension.py ZIP RIG SKELEVO RUNS_FOLDER SEED
"""

import json
import math
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import bpy


def scene_state() -> dict:
    """What a cancelled run must leave as it was."""
    view_layer = bpy.context.view_layer
    return {
        "objects": sorted(
            (o.name, o.type, [round(v, 6) for v in o.matrix_world.translation]) for o in bpy.data.objects
        ),
        "actions": sorted(a.name for a in bpy.data.actions),
        "assigned": {
            o.name: o.animation_data.action.name
            for o in bpy.data.objects
            if o.animation_data and o.animation_data.action
        },
        "selected": sorted(o.name for o in view_layer.objects if o.select_get()),
        "active": view_layer.objects.active.name,
        "frame": bpy.context.scene.frame_current,
    }


def refusal() -> str:
    """The one line the Learn operator refuses with (Blender raises an operator's error
    report as RuntimeError when it runs without a window)."""
    try:
        bpy.ops.skelevo.learn()
    except RuntimeError as error:
        return str(error).strip()
    return "not refused"


def heads(armature, bones, frame: int) -> dict[str, list[float]]:
    bpy.context.scene.frame_set(frame)
    world = armature.matrix_world
    return {name: list(world @ armature.pose.bones[name].head) for name in bones}


def install(zip_path: str, skelevo: str, runs: str):
    """Installs and enables the extension in an empty scene; returns (installed, module
    name, module, preferences)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    installed = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    module = next(name for name in bpy.context.preferences.addons.keys() if name.endswith(".skelevo"))
    preferences = bpy.context.preferences.addons[module].preferences
    preferences.skelevo_command, preferences.runs_folder = skelevo, runs
    return installed, module, sys.modules[module], preferences


def armature_alone(zip_path: str, rig: str, skelevo: str, runs: str, seed: int) -> None:
    """A BVH imported by Blender: an armature that deforms no mesh, learned on as it is."""
    _, _, extension, _ = install(zip_path, skelevo, runs)
    bpy.ops.import_anim.bvh(filepath=rig)
    armature = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    bpy.context.view_layer.objects.active = armature
    scene = bpy.context.scene
    scene.render.fps, scene.frame_current = 24, 1
    scene.skelevo.seed = seed
    meshes = len(bpy.data.meshes)
    result = bpy.ops.skelevo.learn()
    skeleton_file = next(Path(extension.shown["run_dir"]).parent.glob("*.skeleton.toml"))
    mapped = extension.pipeline.read_bone_map(skeleton_file)
    action = armature.animation_data.action
    first, last = (round(f) for f in action.frame_range)
    names = sorted(set(mapped.values()))
    world = armature.matrix_world
    with open(skeleton_file, "rb") as file:
        metres_per_unit = tomllib.load(file)["rig"]["scale"]
    floor = min((world @ v).z for b in armature.data.bones for v in (b.head_local, b.tail_local))
    report = {
        "learn": {"result": sorted(result), "status": extension.shown["status"]},
        "floor": floor,  # the rig's lowest point at rest: the motion's floor
        "metres_per_unit": metres_per_unit,
        "action": {"name": action.name, "frames": [first, last], "mapped": mapped},
        "stand_in_removed": len(bpy.data.meshes) == meshes and all(o.type == "ARMATURE" for o in bpy.data.objects),
        "panel_map": {b.skelevo_bone: b.rig_bone for b in armature.skelevo_bones},
        "rest": {n: list(world @ armature.data.bones[n].head_local) for n in names},
        "last": heads(armature, names, last),
    }
    print("BLENDER-REPORT " + json.dumps(report))


def main(zip_path: str, rig: str, skelevo: str, runs: str, seed: int) -> None:
    installed, module, extension, preferences = install(zip_path, skelevo, runs)
    bpy.ops.import_scene.gltf(filepath=rig)
    armature = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    # Placed as a user's character would be: turned and moved away from the origin (the
    # importer parents it to an empty, which the extension does not export).
    armature.parent.rotation_mode = "XYZ"
    armature.parent.rotation_euler.z = math.radians(90)
    armature.parent.location = (0.5, -1.0, 0.0)
    bpy.context.view_layer.update()
    bpy.context.view_layer.objects.active = armature
    scene = bpy.context.scene
    scene.render.fps, scene.frame_current = 24, 10
    scene.skelevo.seed = seed
    report = {"installed": sorted(installed), "module": module}

    # Refused in one line, nothing written: skelevo not where the preference says; an
    # armature with no bones.
    before = scene_state()
    preferences.skelevo_command = str(Path(runs) / "no-such-skelevo")
    refused = {"no skelevo": refusal()}
    preferences.skelevo_command = skelevo
    bare = bpy.data.objects.new("Bare", bpy.data.armatures.new("Bare"))
    bpy.context.scene.collection.objects.link(bare)
    bpy.context.view_layer.objects.active = bare
    refused["no bones"] = refusal()
    bpy.data.objects.remove(bare)
    bpy.data.armatures.remove(bpy.data.armatures["Bare"])
    bpy.context.view_layer.objects.active = armature
    report["refused"] = refused
    report["refused_wrote_nothing"] = not Path(runs).exists() or not any(Path(runs).iterdir())
    report["refused_scene_unchanged"] = scene_state() == before

    # Cancel midway: the first iteration row is printed, then Cancel.
    before = scene_state()
    learning = extension.start_learning(bpy.context)
    deadline = time.monotonic() + 120
    while learning.poll() and learning.progress.iteration < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    report["cancelled_at"] = {"step": learning.progress.step, "iteration": learning.progress.iteration}
    bpy.ops.skelevo.cancel()
    extension.finish_learning(bpy.context, learning)
    report["cancelled_process_ended"] = learning._process.poll() is not None
    report["scene_unchanged"] = scene_state() == before

    # The bone map, as the panel shows it; Learn passes it to skelevo as --map.
    bpy.ops.skelevo.detect_bones()
    report["detected"] = {b.skelevo_bone: b.rig_bone for b in armature.skelevo_bones}

    # The operator, as a script calls it (the button runs the same, polled by a timer).
    started = time.monotonic()
    result = bpy.ops.skelevo.learn()
    report["learn"] = {
        "result": sorted(result),
        "seconds": time.monotonic() - started,
        "status": extension.shown["status"],
    }
    action = armature.animation_data.action
    skeleton_file = next(Path(extension.shown["run_dir"]).parent.glob("*.skeleton.toml"))
    mapped = report["run_map"] = extension.pipeline.read_bone_map(skeleton_file)  # what the run used
    first, last = (round(f) for f in action.frame_range)
    keyed = sorted(
        {c.data_path.split('"')[1] for c in _fcurves(action, armature) if c.data_path.startswith("pose.bones")}
    )
    report["action"] = {"name": action.name, "frames": [first, last], "keyed_bones": keyed, "mapped": mapped}
    names = sorted(set(mapped.values()))
    world = armature.matrix_world
    report["rest"] = {n: list(world @ armature.data.bones[n].head_local) for n in names}
    ours = [heads(armature, names, frame) for frame in range(first, last + 1)]
    report["last"] = ours[-1]

    # The command line on the same rig file (the one the operator exported), task and seed.
    work = Path(extension.shown["run_dir"]).parent
    rig_file = next(work.glob("*.glb"))
    cli = work / "cli"
    cli.mkdir()
    for command in (
        [skelevo, "skeleton", "--from", str(rig_file), "--out", str(cli / "rig.skeleton.toml")],
        [
            skelevo,
            "run",
            "--task",
            "chair",  # the panel's default task
            "--skeleton",
            str(cli / "rig.skeleton.toml"),
            "--seed",
            str(seed),
            "--out",
            str(cli / "run"),
            "--no-render",
        ],
        [skelevo, "export", str(cli / "run"), "--onto", str(rig_file), "--fps", "24"],
    ):
        subprocess.run(command, check=True, capture_output=True)
    exported = next((cli / "run").glob(f"{rig_file.stem}-*.glb"))
    known = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=str(exported))
    theirs_armature = next(o for o in bpy.data.objects if o not in known and o.type == "ARMATURE")
    theirs_action = next(a for a in bpy.data.actions if a.name.startswith("skelevo "))
    theirs_armature.animation_data.action = theirs_action
    if hasattr(theirs_armature.animation_data, "action_slot") and theirs_action.slots:
        theirs_armature.animation_data.action_slot = theirs_action.slots[0]
    start = round(theirs_action.frame_range[0])
    worst = 0.0
    for k, positions in enumerate(ours):
        other = heads(theirs_armature, names, start + k)
        for name in names:
            worst = max(worst, sum((a - b) ** 2 for a, b in zip(positions[name], other[name], strict=True)) ** 0.5)
    report["cli"] = {"frames": round(theirs_action.frame_range[1]) - start + 1, "worst_joint_distance_m": worst}
    print("BLENDER-REPORT " + json.dumps(report))


def _fcurves(action, armature):
    """An action's F-curves, in Blender 4.2-4.3 (action.fcurves) and 4.4+ (slots)."""
    if hasattr(action, "layers") and action.layers:
        from bpy_extras import anim_utils

        slot = armature.animation_data.action_slot
        return anim_utils.action_get_channelbag_for_slot(action, slot).fcurves
    return action.fcurves


if __name__ == "__main__":
    (armature_alone if sys.argv[2].endswith(".bvh") else main)(*sys.argv[1:5], int(sys.argv[5]))
