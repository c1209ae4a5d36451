"""Blender's side of the round trip: the selected armature out as a glb for skelevo, and
the learned motion back in as an Action keyed on the armature's own bones."""

from __future__ import annotations

import re
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from .motion import JointMotion

# glTF's axes (Y up) to Blender's (Z up): Blender's exporter writes (x, y, z) as (x, z, -y).
GLTF_TO_BLENDER = Matrix(((1, 0, 0, 0), (0, 0, -1, 0), (0, 1, 0, 0), (0, 0, 0, 1)))


def file_stem(name: str) -> str:
    """The armature's name as a file name (what the skelevo files are named after)."""
    return re.sub(r"[^\w.-]+", "_", name).strip("._") or "rig"


def deformed_meshes(armature: bpy.types.Object) -> list[bpy.types.Object]:
    """The meshes the armature deforms: an Armature modifier on it, or parented to it."""
    return [
        o
        for o in bpy.data.objects
        if o.type == "MESH"
        and (o.parent == armature or any(m.type == "ARMATURE" and m.object == armature for m in o.modifiers))
    ]


def export_rig(armature: bpy.types.Object, path: Path) -> None:
    """Writes the armature at rest with the meshes it deforms as a glb, creating its
    folder: their skin is where skelevo finds the soles and the top of the head. An
    armature that deforms no mesh (a BVH import) goes out with a stand-in skin, a point at
    each bone's head and tail (what a BVH's joints and end sites give skelevo), made for
    the export and removed after it. Selection and active object are put back as they were."""
    if not armature.data.bones:
        raise ValueError(f"{armature.name}: the armature has no bones")
    path.parent.mkdir(parents=True, exist_ok=True)
    meshes = deformed_meshes(armature)
    stand_in = None if meshes else _bone_points(armature)
    view_layer = bpy.context.view_layer
    selected = [o for o in view_layer.objects if o.select_get()]
    active = view_layer.objects.active
    try:
        for o in view_layer.objects:
            o.select_set(o == armature or o in meshes or o == stand_in)
        bpy.ops.export_scene.gltf(
            filepath=str(path),
            export_format="GLB",
            use_selection=True,
            export_animations=False,
            export_yup=True,
            export_apply=False,
            export_materials="NONE",
            export_rest_position_armature=True,
        )
    finally:
        for o in view_layer.objects:
            o.select_set(o in selected)
        view_layer.objects.active = active
        if stand_in is not None:
            mesh = stand_in.data
            bpy.data.objects.remove(stand_in)
            bpy.data.meshes.remove(mesh)


def _bone_points(armature: bpy.types.Object) -> bpy.types.Object:
    """A mesh of one sliver of a triangle per bone (its head, its tail, and a point a
    thousandth of its length beside the head: the exporter writes faces, not loose
    points), each weighted wholly to its bone, parented to and deformed by the armature,
    in the scene until removed."""
    bones = list(armature.data.bones)
    points = []
    for bone in bones:
        beside = bone.head_local + bone.matrix_local.col[0].xyz * (0.001 * bone.length)
        points += [tuple(bone.head_local), tuple(bone.tail_local), tuple(beside)]
    mesh = bpy.data.meshes.new(f"{armature.name} skelevo points")
    mesh.from_pydata(points, [], [(3 * k, 3 * k + 1, 3 * k + 2) for k in range(len(bones))])
    stand_in = bpy.data.objects.new(mesh.name, mesh)
    bpy.context.scene.collection.objects.link(stand_in)
    stand_in.parent = armature
    stand_in.modifiers.new("Armature", "ARMATURE").object = armature
    for k, bone in enumerate(bones):
        stand_in.vertex_groups.new(name=bone.name).add([3 * k, 3 * k + 1, 3 * k + 2], 1.0, "REPLACE")
    return stand_in


def make_action(armature: bpy.types.Object, motion: JointMotion, name: str, start_frame: int, fps: float):
    """Keys the motion on the armature's bones as a new Action (assigned to it), one key
    per frame from ``start_frame``, location and rotation in each bone's own rotation
    mode; the root bone carries the physics' root motion. Returns the Action.

    Each bone's pose (armature space) is its rest matrix moved by its joint's world change
    D(t) from the glb: P(t) = A D(t) A^-1 R, A taking the glb's armature node frame to
    Blender's armature space; each bone's basis follows from its parent's pose."""
    index = {n: i for i, n in enumerate(motion.names)}
    bones = [b for b in armature.data.bones if b.name in index]
    root_bone = next(b for b in armature.data.bones if b.parent is None)
    armature_node = motion.parents[index[root_bone.name]] if root_bone.name in index else -1
    to_armature = np.array(GLTF_TO_BLENDER) @ (
        np.linalg.inv(motion.rest[armature_node]) if armature_node >= 0 else np.eye(4)
    )
    from_armature = np.linalg.inv(to_armature)
    frames = len(motion.times)
    pose = {}
    for bone in armature.data.bones:  # parents before children
        rest = np.array(bone.matrix_local)
        if bone.name in index:
            pose[bone.name] = to_armature @ motion.delta(index[bone.name]) @ from_armature @ rest
        elif bone.parent is not None:  # not in the file: held at rest under its parent
            pose[bone.name] = pose[bone.parent.name] @ np.linalg.inv(np.array(bone.parent.matrix_local)) @ rest
        else:
            pose[bone.name] = np.broadcast_to(rest, (frames, 4, 4))
    if armature.animation_data is None:
        armature.animation_data_create()
    action = bpy.data.actions.new(name)
    armature.animation_data.action = action
    for bone in bones:
        rest = np.array(bone.matrix_local)
        if bone.parent is None:
            basis = np.linalg.inv(rest) @ pose[bone.name]
        else:
            parent_rest = np.array(bone.parent.matrix_local)
            basis = np.linalg.inv(rest) @ parent_rest @ np.linalg.inv(pose[bone.parent.name]) @ pose[bone.name]
        _key(armature.pose.bones[bone.name], basis, start_frame, fps, motion.times)
    return action


def _key(pose_bone, basis: np.ndarray, start_frame: int, fps: float, times: np.ndarray) -> None:
    """Keys location and rotation of (F, 4, 4) basis matrices at start_frame + t * fps."""
    previous = None
    for matrix, t in zip(basis, times, strict=True):
        location, rotation, _ = Matrix(matrix.tolist()).decompose()
        frame = start_frame + round(float(t) * fps)
        pose_bone.location = location
        pose_bone.keyframe_insert("location", frame=frame, group=pose_bone.name)
        mode = pose_bone.rotation_mode
        if mode == "QUATERNION":
            if previous is not None:
                rotation.make_compatible(previous)
            previous = rotation
            pose_bone.rotation_quaternion = rotation
            pose_bone.keyframe_insert("rotation_quaternion", frame=frame, group=pose_bone.name)
        elif mode == "AXIS_ANGLE":
            axis, angle = rotation.to_axis_angle()
            pose_bone.rotation_axis_angle = (angle, *axis)
            pose_bone.keyframe_insert("rotation_axis_angle", frame=frame, group=pose_bone.name)
        else:
            previous = rotation.to_euler(mode, previous) if previous is not None else rotation.to_euler(mode)
            pose_bone.rotation_euler = previous
            pose_bone.keyframe_insert("rotation_euler", frame=frame, group=pose_bone.name)
