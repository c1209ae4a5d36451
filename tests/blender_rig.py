"""Imports a rig's animation file (.bvh, or .glb with the animation named on the command
line) with Blender's own importers and prints, as JSON, every bone's head height at rest
and at the last key of that animation (Blender world, Z up, metres).

    .venv-blender/bin/python tests/blender_rig.py FILE [ANIMATION]
"""

import json
import sys

import bpy


def main(path: str, animation: str | None) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if path.endswith(".bvh"):
        bpy.ops.import_anim.bvh(filepath=path)
    else:
        bpy.ops.import_scene.gltf(filepath=path)
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    assert len(armatures) == 1, f"expected one armature, found {len(armatures)}"
    armature = armatures[0]
    if animation is not None:  # glTF: one action per animation; play ours
        matches = [a for a in bpy.data.actions if a.name.startswith(animation)]
        assert matches, f"no action {animation!r} among {[a.name for a in bpy.data.actions]}"
        armature.animation_data.action = matches[0]
        if hasattr(armature.animation_data, "action_slot") and matches[0].slots:
            armature.animation_data.action_slot = matches[0].slots[0]
    action = armature.animation_data.action
    start, end = action.frame_range
    world = armature.matrix_world
    rest = {b.name: (world @ b.head_local).z for b in armature.data.bones}
    scene = bpy.context.scene
    scene.frame_set(int(round(end)))
    last = {b.name: (world @ b.head).z for b in armature.pose.bones}
    report = {"frames": [start, end], "rest": rest, "last": last, "bones": [b.name for b in armature.data.bones]}
    print("BLENDER-REPORT " + json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
