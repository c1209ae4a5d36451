"""The learned motion as ``skelevo export --onto`` wrote it: a glb of the user's rig with
one animation ("skelevo <rig>-<task>") driving its joints. No bpy here: numpy only.

Each joint's motion is handed to Blender as a change of its world transform from rest,
D(t) = G(t) G_rest^-1 (glTF world, metres, Y up). Skinning follows the joints' world
transforms, so D is what moves the mesh, whatever local axes the exporter gave each
joint; Blender's bone axes and rolls are never needed.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_COMPONENTS = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_FLOAT = 5126


@dataclass(frozen=True)
class JointMotion:
    """names: the glTF nodes (Blender's bones and objects keep their names in an export);
    parents: each node's parent index (-1: a scene root); times: (F,) s;
    world: (F, N, 4, 4) each node's world transform per frame; rest: (N, 4, 4) at rest."""

    names: list[str]
    parents: np.ndarray
    times: np.ndarray
    world: np.ndarray
    rest: np.ndarray

    def delta(self, node: int) -> np.ndarray:
        """(F, 4, 4): the node's world transform per frame times the inverse of its rest."""
        return self.world[:, node] @ np.linalg.inv(self.rest[node])


def read_motion(path: Path, prefix: str = "skelevo ") -> JointMotion:
    """Reads a glb and samples its last animation whose name starts with ``prefix``:
    every node's world transform at each of that animation's key times."""
    document, binary = _read_glb(Path(path))
    animations = [a for a in document.get("animations", []) if a.get("name", "").startswith(prefix)]
    if not animations:
        raise ValueError(f"{path}: no animation named '{prefix}...'")
    animation = animations[-1]
    nodes = document["nodes"]
    parents = np.full(len(nodes), -1)
    for index, node in enumerate(nodes):
        for child in node.get("children", []):
            parents[child] = index
    rest_trs = [_trs(node) for node in nodes]
    times = None
    animated: dict[int, dict[str, np.ndarray]] = {}
    for channel in animation["channels"]:
        sampler = animation["samplers"][channel["sampler"]]
        keys = _accessor(document, binary, sampler["input"])
        values = _accessor(document, binary, sampler["output"])
        times = keys if times is None or len(keys) > len(times) else times
        animated.setdefault(channel["target"]["node"], {})[channel["target"]["path"]] = values
    frames = len(times)
    local = np.empty((frames, len(nodes), 4, 4))
    for index, (t, r, s) in enumerate(rest_trs):
        paths = animated.get(index, {})
        local[:, index] = _matrix(
            _hold(paths.get("translation"), t, frames),
            _hold(paths.get("rotation"), r, frames),
            _hold(paths.get("scale"), s, frames),
        )
    rest = _matrix(*(np.array([part[k] for part in rest_trs]) for k in range(3)))
    return JointMotion(
        names=[node.get("name", f"node{i}") for i, node in enumerate(nodes)],
        parents=parents,
        times=np.asarray(times, dtype=float),
        world=_chain(local, parents),
        rest=_chain(rest[None], parents)[0],
    )


def _read_glb(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    magic, _, length = struct.unpack_from("<4sII", data)
    if magic != b"glTF" or length > len(data):
        raise ValueError(f"{path}: not a whole glb file")
    offset, document, binary = 12, None, b""
    while offset < length:
        size, kind = struct.unpack_from("<I4s", data, offset)
        chunk = data[offset + 8 : offset + 8 + size]
        if kind == b"JSON":
            document = json.loads(chunk)
        elif kind == b"BIN\x00":
            binary = chunk
        offset += 8 + size
    if document is None:
        raise ValueError(f"{path}: a glb without its JSON chunk")
    return document, binary


def _accessor(document: dict, binary: bytes, index: int) -> np.ndarray:
    accessor = document["accessors"][index]
    if accessor["componentType"] != _FLOAT:
        raise ValueError(f"accessor {index}: expected floats")
    width = _COMPONENTS[accessor["type"]]
    view = document["bufferViews"][accessor["bufferView"]]
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    stride = view.get("byteStride", 4 * width)
    count = accessor["count"]
    rows = np.ndarray((count, width), dtype="<f4", buffer=binary, offset=start, strides=(stride, 4))
    return np.array(rows[:, 0] if width == 1 else rows, dtype=float)


def _trs(node: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if "matrix" in node:  # column-major 4x4: split it into translation, rotation, scale
        matrix = np.array(node["matrix"], dtype=float).reshape(4, 4).T
        scale = np.linalg.norm(matrix[:3, :3], axis=0)
        return matrix[:3, 3], _quaternion(matrix[:3, :3] / scale), scale
    return (
        np.array(node.get("translation", (0.0, 0.0, 0.0)), dtype=float),
        np.array(node.get("rotation", (0.0, 0.0, 0.0, 1.0)), dtype=float),
        np.array(node.get("scale", (1.0, 1.0, 1.0)), dtype=float),
    )


def _hold(values: np.ndarray | None, rest: np.ndarray, frames: int) -> np.ndarray:
    """A channel's values at each frame; the rest value where the node has no channel
    (the last key held if a channel is shorter than the animation)."""
    if values is None:
        return np.broadcast_to(rest, (frames, len(rest)))
    return values[np.minimum(np.arange(frames), len(values) - 1)]


def _matrix(translation: np.ndarray, rotation: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """(..., 4, 4) from translation (..., 3), unit quaternion x, y, z, w (..., 4), scale (..., 3)."""
    x, y, z, w = np.moveaxis(rotation / np.linalg.norm(rotation, axis=-1, keepdims=True), -1, 0)
    r = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
    out = np.zeros(translation.shape[:-1] + (4, 4))
    out[..., :3, :3] = r * scale[..., None, :]
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def _quaternion(r: np.ndarray) -> np.ndarray:
    """x, y, z, w of a rotation matrix (3, 3)."""
    w = np.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return np.array([x, y, z, w])


def _chain(local: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """World transforms (F, N, 4, 4) from local ones, parents before children or not."""
    world = np.empty_like(local)
    done = np.zeros(len(parents), dtype=bool)

    def resolve(index: int) -> None:
        if done[index]:
            return
        parent = parents[index]
        if parent < 0:
            world[:, index] = local[:, index]
        else:
            resolve(parent)
            world[:, index] = world[:, parent] @ local[:, index]
        done[index] = True

    for index in range(len(parents)):
        resolve(index)
    return world
