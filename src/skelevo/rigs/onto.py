"""The learned motion handed back on the user's rig: ``skelevo export RUN_DIR --onto FILE``.

Every rig joint rides rigidly on the simulated bone it was mapped to or, if unmapped,
on its nearest mapped ancestor's (``RigBody.carriers``): at each frame its world
transform is the bone's motion from the standing reference pose applied to the joint's
canonical transform. As each bone of the body starts at a rig joint, the rig's own
offsets chain the joints to exactly where the simulation put them; only rotations (and
the root's translation) are written, so the rig's rest-pose rolls, lengths, meshes and
skin are untouched, and unmapped joints keep their rest pose relative to their parent.
A joint above the hips (a root at the floor) stays as it rests.

Written: ``<rig>-<task>.glb`` (the rig's document and data as they were, every buffer
and image in one binary chunk, plus one animation) and ``<rig>-<task>.bvh`` (the rig's
hierarchy, names, offsets and channels). A glTF rig gets both; a BVH rig its BVH.
"""

from __future__ import annotations

import base64
import copy
import hashlib
import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from skelevo.errors import ConfigError
from skelevo.exports.bvh import _numbers, euler_angles
from skelevo.exports.gltf import _glb
from skelevo.exports.pose_track import _sign_continuous
from skelevo.rigs.body import RigBody, rig_body
from skelevo.rigs.reading import Rig, read_rig
from skelevo.skeleton import Skeleton

AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True)
class RigMotion:
    """A motion on a rig: world transforms of its joints, (frames, n, 4, 4), in rig space,
    at fps; and the simulated bones' origins (frames, bones, 3), standing frame, metres."""

    body: RigBody
    world: np.ndarray
    fps: float
    bone_origins: dict[str, np.ndarray]


def imported_rig(skeleton_text: str, run_dir: Path) -> dict:
    """Returns the ``[rig]`` table of a run's skeleton file; ConfigError if it has none."""
    rig = tomllib.loads(skeleton_text).get("rig")
    if not isinstance(rig, dict) or not {"file", "sha256", "scale", "bones"} <= rig.keys():
        raise ConfigError(
            f"{run_dir}: its skeleton was not imported from a rig; import the rig as a skeleton "
            "(skelevo.rigs.import_rig, or `skelevo skeleton` from the rig file) and run on that"
        )
    return rig


def rig_for_run(run_dir: Path, rig_path: Path, skeleton: Skeleton, skeleton_text: str) -> RigBody:
    """Returns the rig file on the run's body, checked to be the rig the body was built from."""
    imported = imported_rig(skeleton_text, run_dir)
    data = _read(rig_path)
    if hashlib.sha256(data).hexdigest() != imported["sha256"]:
        raise ConfigError(
            f"{rig_path}: not the rig this run's skeleton was imported from ({imported['file']}; "
            "the file's SHA-256 differs)"
        )
    rig = read_rig(rig_path)
    missing = [name for name in imported["bones"].values() if name not in rig.names]
    if missing:
        raise ConfigError(f"{rig_path}: has no joint {missing[0]!r} of the run's bone map")
    given = {bone: rig.index(name) for bone, name in imported["bones"].items()}
    body = rig_body(rig, given, sex=skeleton.sex or "male", scale=float(imported["scale"]))
    rest = rest_origins(skeleton)
    joints = [(bone, j) for bone, j in body.origins.items() if bone != "Spine1"]  # Spine1 starts at the mid-hip
    apart = max(float(np.linalg.norm(body.canonical[j][:3, 3] - rest[bone])) for bone, j in joints)
    if apart > 1e-3:
        raise ConfigError(
            f"{run_dir}: its skeleton's joints are {apart * 1000:.1f} mm from where {rig_path} puts them now "
            "(imported by another version of skelevo?); import the rig again and run on it"
        )
    return body


def _read(path: Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror})") from None


def rest_origins(skeleton: Skeleton) -> dict[str, np.ndarray]:
    """Returns each bone's origin in the standing reference pose, standing frame, m."""
    out: dict[str, np.ndarray] = {}
    for bone in skeleton.bones:
        base = out[bone.parent] if bone.parent is not None else np.zeros(3)
        out[bone.name] = base + np.asarray(bone.offset)
    return out


def rig_motion(body: RigBody, built, qpos: np.ndarray, fps: float) -> RigMotion:
    """Returns the rig's joints following the simulated bones through qpos (frames x nq)."""
    model, skeleton = built.model, built.skeleton
    data = mujoco.MjData(model)
    names = [b.name for b in skeleton.bones]
    ids = built.body_ids
    frames = len(qpos)
    bone_world = np.tile(np.eye(4), (frames, len(names), 1, 1))
    for f, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        bone_world[f, :, :3, :3] = data.xmat[ids].reshape(-1, 3, 3)
        bone_world[f, :, :3, 3] = data.xpos[ids]
    rest = rest_origins(skeleton)
    from_standing = np.linalg.inv(body.to_standing)
    world = np.empty((frames, len(body.rig.names), 4, 4))
    for j, carrier in enumerate(body.carriers):
        if carrier is None:
            world[:, j] = from_standing @ body.canonical[j]
            continue
        undo_rest = np.eye(4)
        undo_rest[:3, 3] = -rest[carrier]
        world[:, j] = from_standing @ bone_world[:, names.index(carrier)] @ undo_rest @ body.canonical[j]
    origins = {name: bone_world[:, k, :3, 3] for k, name in enumerate(names)}
    return RigMotion(body=body, world=world, fps=fps, bone_origins=origins)


def local_transforms(rig: Rig, world: np.ndarray) -> np.ndarray:
    """Returns each joint's transform relative to its parent (a root: to the node it
    hangs from), (frames, n, 4, 4), from world transforms (frames, n, 4, 4)."""
    parents = np.where(rig.parents[None, :, None, None] >= 0, world[:, np.maximum(rig.parents, 0)], rig.root_parents)
    return np.linalg.solve(parents, world)


def _rotation(linear: np.ndarray) -> np.ndarray:
    """Returns the nearest rotation matrices (..., 3, 3) to linear parts without their scale."""
    u, _, vt = np.linalg.svd(linear)
    fix = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    u[..., :, -1] *= fix[..., None]
    return u @ vt


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """Returns unit quaternions (frames, 4) as (x, y, z, w) of rotation matrices
    (frames, 3, 3), sign-continuous from frame to frame."""
    r = rotations
    w = np.sqrt(np.maximum(0.0, 1 + r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1 + r[..., 0, 0] - r[..., 1, 1] - r[..., 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1 - r[..., 0, 0] + r[..., 1, 1] - r[..., 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1 - r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2])) / 2
    x = np.copysign(x, r[..., 2, 1] - r[..., 1, 2])
    y = np.copysign(y, r[..., 0, 2] - r[..., 2, 0])
    z = np.copysign(z, r[..., 1, 0] - r[..., 0, 1])
    q = np.stack([x, y, z, w], axis=-1)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return _sign_continuous(q[:, None])[:, 0]


# --- glTF -------------------------------------------------------------------------------


def _joined_binary(rig: Rig, document: dict) -> bytearray:
    """Moves every buffer and image of the document into one binary chunk (in place on
    the document); returns the chunk."""
    source = Path(rig.source)
    blob = bytearray()
    starts = []
    for buffer, data in zip(document.get("buffers", []), rig.gltf.buffers, strict=True):  # read with the rig
        blob += b"\0" * (-len(blob) % 4)
        starts.append(len(blob))
        blob += data[: buffer["byteLength"]]
    for view in document.get("bufferViews", []):
        view["byteOffset"] = starts[view.get("buffer", 0)] + view.get("byteOffset", 0)
        view["buffer"] = 0
    for image in document.get("images", []):
        uri = image.pop("uri", None)
        if uri is None:
            continue
        if uri.startswith("data:"):
            image["mimeType"] = uri[5:].split(";", 1)[0]
            data = base64.b64decode(uri.split(",", 1)[1])
        else:
            data = _read(source.parent / uri)
            image["mimeType"] = "image/png" if uri.lower().endswith(".png") else "image/jpeg"
        image["bufferView"] = _add_view(document, blob, bytes(data))
    return blob


def _add_view(document: dict, blob: bytearray, data: bytes) -> int:
    blob += b"\0" * (-len(blob) % 4)
    document.setdefault("bufferViews", []).append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
    blob += data
    return len(document["bufferViews"]) - 1


def _add_accessor(document: dict, blob: bytearray, values: np.ndarray, kind: str, bounds: bool = False) -> int:
    values = np.ascontiguousarray(values, dtype="<f4")
    accessor = {
        "bufferView": _add_view(document, blob, values.tobytes()),
        "componentType": 5126,
        "count": len(values),
        "type": kind,
    }
    if bounds:
        accessor["min"] = values.reshape(len(values), -1).min(axis=0).tolist()
        accessor["max"] = values.reshape(len(values), -1).max(axis=0).tolist()
    document.setdefault("accessors", []).append(accessor)
    return len(document["accessors"]) - 1


def glb_onto(motion: RigMotion, name: str) -> bytes:
    """Returns the rig's glTF document and data, unchanged, as one .glb with one more
    animation (``name``) driving its joints."""
    rig = motion.body.rig
    document = copy.deepcopy(rig.gltf.document)
    blob = _joined_binary(rig, document)
    document["buffers"] = [{"byteLength": 0}]
    local, animated = written_locals(rig, motion.world)
    times = np.arange(len(local)) / motion.fps
    time_accessor = _add_accessor(document, blob, times, "SCALAR", bounds=True)
    animation = {"name": name, "channels": [], "samplers": []}
    for j, node_index in enumerate(rig.gltf.nodes):
        node = document["nodes"][node_index]
        if "matrix" in node:  # an animated node takes TRS; the same transform
            _to_trs(node)
        scale = np.asarray(node.get("scale", (1.0, 1.0, 1.0)), float)
        for path in animated[j]:
            if path == "rotation":
                values, kind = _quaternions(_rotation(local[:, j, :3, :3] / scale)), "VEC4"
            else:
                values, kind = local[:, j, :3, 3], "VEC3"
            animation["samplers"].append(
                {"input": time_accessor, "output": _add_accessor(document, blob, values, kind)}
            )
            animation["channels"].append(
                {"sampler": len(animation["samplers"]) - 1, "target": {"node": node_index, "path": path}}
            )
    document.setdefault("animations", []).append(animation)
    blob += b"\0" * (-len(blob) % 4)
    document["buffers"][0]["byteLength"] = len(blob)
    return _glb(document, bytes(blob))


def _to_trs(node: dict) -> None:
    matrix = np.array(node.pop("matrix"), float).reshape(4, 4).T
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    node["translation"] = matrix[:3, 3].tolist()
    node["rotation"] = _quaternions(_rotation(matrix[:3, :3] / scale)[None])[0].tolist()
    node["scale"] = scale.tolist()


# --- BVH --------------------------------------------------------------------------------


def bvh_onto(motion: RigMotion) -> str:
    """Returns the rig's BVH (a BVH rig's own hierarchy, or one written from a glTF rig's
    joints) with the motion. Rotations are relative to the rest pose, as BVH has them;
    the root's OFFSET is zero and its position channels absolute (as ``best.bvh``)."""
    rig = motion.body.rig
    if rig.bvh is not None:
        channels, offsets = rig.bvh.channels, rig.bvh.offsets.copy()
        offsets[rig.parents < 0] = 0.0  # the root's position channels are absolute, its OFFSET zero
        end_sites = rig.bvh.end_sites
        rest_rotation = np.tile(np.eye(3), (len(rig.names), 1, 1))
    else:  # a glTF rig: its joints with offsets from their rest positions, rest rotations zero
        position = rig.rest[:, :3, 3]
        offsets = np.array([position[j] - position[p] if p >= 0 else np.zeros(3) for j, p in enumerate(rig.parents)])
        channels = tuple(
            ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
            if p < 0
            else ("Zrotation", "Xrotation", "Yrotation")
            for p in rig.parents
        )
        end_sites = {}
        rest_rotation = rig.rest[:, :3, :3]
    # BVH rotations: each joint's world rotation relative to its rest one (the scales
    # cancel), made local.
    world = _rotation(motion.world[:, :, :3, :3] @ np.linalg.inv(rest_rotation)[None])
    parents = np.maximum(rig.parents, 0)
    local = np.where(rig.parents[None, :, None, None] >= 0, np.swapaxes(world[:, parents], -1, -2) @ world, world)
    lines = ["HIERARCHY"]
    order = []

    def write(j: int, depth: int) -> None:
        pad = "  " * depth
        order.append(j)
        lines.extend([f"{pad}{'ROOT' if rig.parents[j] < 0 else 'JOINT'} {rig.names[j]}", f"{pad}{{"])
        lines.append(f"{pad}  OFFSET {_numbers(offsets[j])}")
        lines.append(f"{pad}  CHANNELS {len(channels[j])} {' '.join(channels[j])}")
        for child in rig.children(j):
            write(child, depth + 1)
        for site in end_sites.get(j, []):
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {_numbers(site)}", f"{pad}  }}"])
        if not rig.children(j) and not end_sites.get(j):
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 0 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    roots = [j for j in range(len(rig.names)) if rig.parents[j] < 0]
    if len(roots) != 1:
        raise ConfigError(f"{rig.source}: a BVH needs one root joint; this rig has {len(roots)}")
    write(roots[0], 0)
    columns = []
    for j in order:
        rotation_axes = [AXIS_INDEX[c[0]] for c in channels[j] if c.endswith("rotation")]
        angles = np.unwrap(np.degrees(euler_angles(local[:, j], tuple(rotation_axes))), period=360.0, axis=0)
        angle = iter(angles.T)
        for channel in channels[j]:
            if channel.endswith("position"):
                value = (
                    motion.world[:, j, AXIS_INDEX[channel[0]], 3]
                    if rig.parents[j] < 0
                    else np.full(len(local), offsets[j][AXIS_INDEX[channel[0]]])
                )
                columns.append(value)
            else:
                columns.append(next(angle))
    lines.extend(["MOTION", f"Frames: {len(local)}", f"Frame Time: {1.0 / motion.fps:.9f}"])
    lines.extend(_numbers(row) for row in np.stack(columns, axis=1))
    return "\n".join(lines) + "\n"


def joint_error(motion: RigMotion, posed: np.ndarray) -> float:
    """Returns the worst distance, m, over all frames between each mapped rig joint as
    the written file poses it (world transforms (frames, n, 4, 4), rig space) and where
    its simulated bone, moving rigidly, carries it."""
    body = motion.body
    found = np.einsum("ij,fnjk->fnik", body.to_standing, posed)[..., :3, 3]
    carried = np.einsum("ij,fnjk->fnik", body.to_standing, motion.world)[..., :3, 3]
    worst = 0.0
    # each bone's origin joint against the simulated origin; the hips (whose bone starts
    # at the mid-hip point), the head and the chest against where the bone carries them
    checks = [(j, motion.bone_origins[bone]) for bone, j in body.origins.items() if bone != "Spine1"]
    checks += [
        (j, carried[:, j]) for j in set(body.mapping.values()) - set(body.origins.values()) | {body.origins["Spine1"]}
    ]
    for j, expected in checks:
        worst = max(worst, float(np.linalg.norm(found[:, j] - expected, axis=-1).max()))
    return worst


def written_locals(rig: Rig, world: np.ndarray) -> tuple[np.ndarray, dict[int, tuple[str, ...]]]:
    """Returns the local transforms (frames, n, 4, 4) a file holds for these world ones:
    rotations in float32; translations the rest's unless animated; and which of
    "rotation" and "translation" each joint animates."""
    local = local_transforms(rig, world)
    written = np.tile(np.array([rig.local(j) for j in range(len(rig.names))]), (len(local), 1, 1, 1))
    animated = {}
    for j in range(len(rig.names)):
        paths = []
        if np.abs(local[:, j, :3, :3] - written[:, j, :3, :3]).max() > 1e-7:
            paths.append("rotation")
            written[:, j, :3, :3] = local[:, j, :3, :3].astype(np.float32)
        if np.abs(local[:, j, :3, 3] - written[:, j, :3, 3]).max() > 1e-7:
            paths.append("translation")
            written[:, j, :3, 3] = local[:, j, :3, 3].astype(np.float32)
        animated[j] = tuple(paths)
    return written, animated


def world_from_locals(rig: Rig, local: np.ndarray) -> np.ndarray:
    """Returns world transforms (frames, n, 4, 4) from local ones, parents first."""
    world = np.empty_like(local)
    for j in sorted(range(len(rig.names)), key=rig.depth):
        parent = rig.parents[j]
        world[:, j] = (world[:, parent] if parent >= 0 else rig.root_parents[j]) @ local[:, j]
    return world
