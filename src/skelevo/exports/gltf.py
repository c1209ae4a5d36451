"""glTF 2.0 binary (.glb) of a pose track: a skin over the bones, a mesh, one animation.

Y-up, metres, the character facing +Z (glTF's conventions). Each bone is a node with
translation (its offset) and rotation (unit quaternion, x y z w); the animation keys
every bone's rotation and the root's translation at every frame (LINEAR). The mesh is
the physics geometry (boxes, spheres, capsules) in the bind pose, every vertex bound
rigidly to its bone; since the rest pose has no rotations, a bone's inverse bind
matrix is a translation by minus its rest position.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass

import numpy as np

from skelevo import __version__
from skelevo.exports.pose_track import TO_Y_UP, PoseTrack
from skelevo.skeleton import Geom, Skeleton

FLOAT, UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT = 5126, 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
TYPES = {1: "SCALAR", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


def _box(half: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (vertices, normals, triangles) of a box with these half sizes, flat faces."""
    vertices, normals, triangles = [], [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for sign in (-1.0, 1.0):
            base = len(vertices)
            for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                corner = np.zeros(3)
                corner[axis], corner[u], corner[v] = sign * half[axis], su * half[u], sv * half[v]
                vertices.append(corner)
                normals.append(np.eye(3)[axis] * sign)
            triangles += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(vertices), np.array(normals), np.array(triangles)


def _capsule(radius: float, half_length: float, segments: int = 16, rings: int = 6):
    """Returns (vertices, normals, triangles) of a capsule along z centred at the origin
    (a sphere when half_length is 0): pole, latitude rings, pole."""
    top = [(np.pi / 2 * (1 - k / rings), half_length) for k in range(1, rings + 1)]
    bottom = [(-np.pi / 2 * k / rings, -half_length) for k in range(rings)]
    if half_length == 0:
        bottom = bottom[1:]  # one equator for a sphere
    theta = 2 * np.pi * np.arange(segments) / segments
    normals = [np.array([0.0, 0.0, 1.0])]
    shifts = [half_length]
    for phi, shift in top + bottom:
        for t in theta:
            normals.append(np.array([np.cos(phi) * np.cos(t), np.cos(phi) * np.sin(t), np.sin(phi)]))
            shifts.append(shift)
    normals.append(np.array([0.0, 0.0, -1.0]))
    shifts.append(-half_length)
    normals = np.array(normals)
    vertices = radius * normals + np.array(shifts)[:, None] * [0.0, 0.0, 1.0]
    n_rings, last = len(top) + len(bottom), len(normals) - 1
    triangles = []
    for s in range(segments):
        s1 = (s + 1) % segments
        triangles.append((0, 1 + s, 1 + s1))
        for r in range(n_rings - 1):
            a, b = 1 + r * segments, 1 + (r + 1) * segments
            triangles += [(a + s, b + s, b + s1), (a + s, b + s1, a + s1)]
        base = 1 + (n_rings - 1) * segments
        triangles.append((base + s, last, base + s1))
    return vertices, normals, np.array(triangles)


def geom_mesh(geom: Geom) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (vertices, normals, triangles) of a geom in its bone's frame (MuJoCo
    axes, metres), triangles counter-clockwise seen from outside."""
    if geom.type == "box":
        vertices, normals, triangles = _box(np.array(geom.size))
        vertices = vertices + geom.pos
    elif geom.type == "sphere":
        vertices, normals, triangles = _capsule(geom.size[0], 0.0)
        vertices = vertices + geom.pos
    else:
        start, end = np.array(geom.fromto[:3]), np.array(geom.fromto[3:])
        axis = (end - start) / np.linalg.norm(end - start)
        side = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        side /= np.linalg.norm(side)
        frame = np.column_stack([side, np.cross(axis, side), axis])  # local z -> axis
        vertices, normals, triangles = _capsule(geom.size[0], np.linalg.norm(end - start) / 2)
        vertices, normals = vertices @ frame.T + (start + end) / 2, normals @ frame.T
    # Wind every triangle counter-clockwise from outside (its normal along the vertices').
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    facing = np.einsum("ij,ij->i", np.cross(b - a, c - a), normals[triangles].sum(axis=1))
    triangles = np.where((facing < 0)[:, None], triangles[:, ::-1], triangles)
    return vertices, normals, triangles


class _Buffer:
    """The binary chunk and the bufferViews and accessors that point into it."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, component: int, target: int | None = None, bounds: bool = False) -> int:
        """Appends array (count x width) as one accessor; returns its index."""
        dtype = {FLOAT: "<f4", UNSIGNED_BYTE: "u1", UNSIGNED_SHORT: "<u2", UNSIGNED_INT: "<u4"}[component]
        array = np.ascontiguousarray(array, dtype=dtype)
        flat = array.reshape(len(array), -1)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": array.nbytes}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.data += array.tobytes()
        self.data += b"\0" * (-len(self.data) % 4)
        accessor = {
            "bufferView": len(self.views) - 1,
            "componentType": component,
            "count": len(flat),
            "type": TYPES[flat.shape[1]],
        }
        if bounds:
            accessor["min"] = flat.min(axis=0).tolist()
            accessor["max"] = flat.max(axis=0).tolist()
        self.accessors.append(accessor)
        return len(self.accessors) - 1


def rest_positions(track: PoseTrack) -> np.ndarray:
    """Returns each bone's rest (bind) world position, Y-up metres, (bones x 3)."""
    rest = np.zeros_like(track.offsets)
    for b, parent in enumerate(track.parents):  # parents come before children
        rest[b] = track.offsets[b] + (rest[parent] if parent >= 0 else 0.0)
    return rest


@dataclass(frozen=True)
class Actor:
    """One animated skeleton of a glTF scene: its pose track, its bones, a prefix for its
    node names (to tell several apart) and where it stands (Y-up shift, metres)."""

    track: PoseTrack
    skeleton: Skeleton
    prefix: str = ""
    shift: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _skinned_mesh(actor: Actor, buffer: _Buffer) -> dict:
    """Returns the mesh primitive of an actor's geometry in its bind pose, every vertex
    bound to its bone with weight 1."""
    track = actor.track
    rest = rest_positions(track) + actor.shift
    parts = []
    for b, name in enumerate(track.names):
        for geom in actor.skeleton.bone(name).geoms:
            vertices, normals, triangles = geom_mesh(geom)
            parts.append((vertices @ TO_Y_UP.T + rest[b], normals @ TO_Y_UP.T, triangles, b))
    starts = np.cumsum([0] + [len(p[0]) for p in parts])
    vertices = np.vstack([p[0] for p in parts])
    indices = np.concatenate([p[2].ravel() + start for p, start in zip(parts, starts, strict=False)])
    joints = np.zeros((len(vertices), 4), dtype=np.uint8)
    joints[:, 0] = np.repeat([p[3] for p in parts], np.diff(starts))
    weights = np.zeros((len(vertices), 4))
    weights[:, 0] = 1.0
    attributes = {
        "POSITION": buffer.add(vertices, FLOAT, ARRAY_BUFFER, bounds=True),
        "NORMAL": buffer.add(np.vstack([p[1] for p in parts]), FLOAT, ARRAY_BUFFER),
        "JOINTS_0": buffer.add(joints, UNSIGNED_BYTE, ARRAY_BUFFER),
        "WEIGHTS_0": buffer.add(weights, FLOAT, ARRAY_BUFFER),
    }
    index_type = UNSIGNED_SHORT if len(vertices) < 65535 else UNSIGNED_INT
    return {
        "attributes": attributes,
        "indices": buffer.add(indices[:, None], index_type, ELEMENT_ARRAY_BUFFER),
        "material": 0,
    }


def glb_bytes(actors: list[Actor], animation: str = "lying-seated-rising-standing") -> bytes:
    """Returns the .glb file of one or more skeletons moving together in one animation
    (each sampled from its own start; one that ends early holds its last pose)."""
    buffer = _Buffer()
    nodes, scene_nodes, meshes, skins, samplers, channels = [], [], [], [], [], []

    def animate(node: int, path: str, times: int, values: np.ndarray) -> None:
        samplers.append({"input": times, "output": buffer.add(values, FLOAT), "interpolation": "LINEAR"})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})

    for actor in actors:
        track, first = actor.track, len(nodes)
        n_bones = len(track.names)
        for b, name in enumerate(track.names):
            node = {"name": actor.prefix + name, "translation": track.offsets[b].tolist()}
            children = [first + c for c in range(n_bones) if track.parents[c] == b]
            if children:
                node["children"] = children
            nodes.append(node)
        nodes[first]["translation"] = (track.offsets[0] + actor.shift).tolist()
        rest = rest_positions(track) + actor.shift
        inverse_bind = np.tile(np.eye(4), (n_bones, 1, 1))
        inverse_bind[:, :3, 3] = -rest
        column_major = inverse_bind.transpose(0, 2, 1).reshape(n_bones, 16)
        skins.append(
            {
                "name": actor.prefix + actor.skeleton.name,
                "joints": list(range(first, first + n_bones)),
                "skeleton": first,
                "inverseBindMatrices": buffer.add(column_major, FLOAT),
            }
        )
        meshes.append({"name": actor.prefix + "body", "primitives": [_skinned_mesh(actor, buffer)]})
        scene_nodes.append(first)
        times = buffer.add(track.times[:, None], FLOAT, bounds=True)
        animate(first, "translation", times, track.positions[:, 0] + actor.shift)
        for b in range(n_bones):
            animate(first + b, "rotation", times, track.local_rotations[:, b])
    for k, actor in enumerate(actors):  # the skinned meshes: scene roots without transforms
        nodes.append({"name": actor.prefix + "body", "mesh": k, "skin": k})
        scene_nodes.append(len(nodes) - 1)

    gltf = {
        "asset": {"version": "2.0", "generator": f"skelevo {__version__}"},
        "scene": 0,
        "scenes": [{"name": actors[0].skeleton.name, "nodes": scene_nodes}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [
            {
                "name": "bone",
                "pbrMetallicRoughness": {
                    "baseColorFactor": [0.8, 0.75, 0.65, 1.0],
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.7,
                },
            }
        ],
        "skins": skins,
        "animations": [{"name": animation, "samplers": samplers, "channels": channels}],
        "accessors": buffer.accessors,
        "bufferViews": buffer.views,
        "buffers": [{"byteLength": len(buffer.data)}],
    }
    return _glb(gltf, bytes(buffer.data))


def _glb(gltf: dict, binary: bytes) -> bytes:
    """Returns the GLB container: 12-byte header, JSON chunk, BIN chunk (4-byte aligned)."""
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    length = 12 + 8 + len(text) + 8 + len(binary)
    return (
        struct.pack("<4sII", b"glTF", 2, length)
        + struct.pack("<I4s", len(text), b"JSON")
        + text
        + struct.pack("<I4s", len(binary), b"BIN\0")
        + binary
    )
