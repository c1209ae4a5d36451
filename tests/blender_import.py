"""Imports a .bvh and a .glb with Blender's own importers (default settings) and prints,
as JSON, what Blender sees at the last frame of each animation, in Blender's world
coordinates (Z up, metres).

Run under the Python that has Blender as a module (``.venv-blender``, see the Makefile):
    .venv-blender/bin/python tests/blender_import.py best.bvh best.glb
"""

import json
import sys

import bpy


def _armature():
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    assert len(armatures) == 1, f"expected one armature, found {len(armatures)}"
    return armatures[0]


def _last_frame(armature) -> dict:
    """Returns the action's keyframe count and, at its last key, every bone's head and
    tail and the height range of the meshes it deforms (Blender world, m)."""
    action = armature.animation_data.action
    keys = sorted({round(k.co[0], 4) for fc in _fcurves(armature, action) for k in fc.keyframe_points})
    scene = bpy.context.scene
    last = keys[-1]
    scene.frame_set(int(last), subframe=last - int(last))
    world = armature.matrix_world
    bones = {b.name: {"head": list(world @ b.head), "tail": list(world @ b.tail)} for b in armature.pose.bones}
    heights = []
    graph = bpy.context.evaluated_depsgraph_get()
    for obj in scene.objects:
        if obj.type == "MESH" and obj.find_armature() == armature:
            evaluated = obj.evaluated_get(graph)
            mesh = evaluated.to_mesh()
            heights += [(evaluated.matrix_world @ v.co).z for v in mesh.vertices]
            evaluated.to_mesh_clear()
    return {
        "bone_names": [b.name for b in armature.data.bones],
        "keyframes": len(keys),
        "first_key": keys[0],
        "last_key": last,
        "scene_fps": scene.render.fps / scene.render.fps_base,
        "bones": bones,
        "mesh_z_range": [min(heights), max(heights)] if heights else None,
    }


def _fcurves(armature, action):
    """Returns the action's F-curves (Blender 4.4+ keeps them in slotted channel bags)."""
    if hasattr(action, "fcurves") and len(action.fcurves):
        return list(action.fcurves)
    from bpy_extras import anim_utils

    slot = armature.animation_data.action_slot
    return list(anim_utils.action_get_channelbag_for_slot(action, slot).fcurves)


def main(paths: list[str]) -> None:
    report = {"blender": bpy.app.version_string}
    for path in paths:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        if path.endswith(".bvh"):
            bpy.ops.import_anim.bvh(filepath=path)
        else:
            bpy.ops.import_scene.gltf(filepath=path)
        report[path] = _last_frame(_armature())
    print("BLENDER-REPORT " + json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1:])
