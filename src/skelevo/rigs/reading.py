"""Reading a user's rig: the joints of a skinned glTF 2.0 file or a BVH file, at rest.

A ``Rig`` is the file's skeleton in the file's own space and units (whatever its up axis
and scale): every joint's rest transform, its parent, and points that bound the body at
rest (the skinned mesh's vertices, or a BVH's end sites), each carried by joints with
weights, so the same points can be posed again. The file's whole content is kept for
writing the rig back (``skelevo.rigs.onto``).

The rest pose is glTF's node transforms as stored, and BVH's offsets with every rotation
zero (the pose its hierarchy describes; a BVH's motion is not read).
"""

from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skelevo.errors import ConfigError
from skelevo.exports.pose_track import quat_to_matrix

RIG_SUFFIXES = (".glb", ".gltf", ".bvh")


@dataclass(frozen=True)
class Rig:
    """A rig's skeleton at rest, in the file's space.

    names: (n,) joint names (a glTF node without a name is ``node<index>``). parents:
    (n,) the parent joint's index, -1 for a root. rest: (n, 4, 4) each joint's world
    transform at rest. root_parents: (n, 4, 4) for a root joint, the world transform of
    the node it hangs from (identity for a BVH; unused for other joints). points: (m, 3)
    rest positions of points on the body; point_joints, point_weights: (m, 4) the joints
    that carry each point and their weights (summing to 1). gltf: the document, its
    binary chunk and each joint's node index (a glTF rig); bvh: each joint's channel
    names and end sites (a BVH rig).
    """

    source: str
    kind: str  # "gltf" or "bvh"
    names: tuple[str, ...]
    parents: np.ndarray
    rest: np.ndarray
    root_parents: np.ndarray
    points: np.ndarray
    point_joints: np.ndarray
    point_weights: np.ndarray
    gltf: GltfPayload | None = None
    bvh: BvhPayload | None = None

    def index(self, name: str) -> int:
        """Returns the index of the joint of this name."""
        return self.names.index(name)

    def children(self, j: int) -> list[int]:
        """Returns the joints whose parent is j."""
        return [int(k) for k in np.flatnonzero(self.parents == j)]

    def is_below(self, j: int, ancestor: int) -> bool:
        """Tells whether joint j hangs (at any depth) below ``ancestor``."""
        while j >= 0:
            j = int(self.parents[j])
            if j == ancestor:
                return True
        return False

    def depth(self, j: int) -> int:
        """Returns how many joints are above joint j."""
        depth = 0
        while self.parents[j] >= 0:
            j, depth = int(self.parents[j]), depth + 1
        return depth

    def local(self, j: int) -> np.ndarray:
        """Returns joint j's rest transform relative to its parent (a root: to the node it hangs from)."""
        parent = self.rest[self.parents[j]] if self.parents[j] >= 0 else self.root_parents[j]
        return np.linalg.solve(parent, self.rest[j])


@dataclass(frozen=True)
class GltfPayload:
    """What writing a glTF rig back needs: its JSON document, the data of each of its
    buffers (a .glb's binary chunk, a .gltf's files or data URIs), and each joint's node
    index."""

    document: dict
    buffers: tuple[bytes, ...]
    nodes: tuple[int, ...]


@dataclass(frozen=True)
class BvhPayload:
    """What writing a BVH rig back needs: each joint's channels, offset (file units) and
    end sites (offsets in file units)."""

    channels: tuple[tuple[str, ...], ...]
    offsets: np.ndarray
    end_sites: dict[int, list[np.ndarray]] = field(default_factory=dict)


def read_rig(path: str | Path) -> Rig:
    """Returns the rig of a .glb, .gltf or .bvh file; ConfigError (one line naming the
    file) when it cannot be read as one."""
    path = Path(path)
    if path.suffix.lower() not in RIG_SUFFIXES:
        raise ConfigError(f"{path}: expected a .glb, .gltf or .bvh file (FBX: convert it to glTF first)")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror})") from None
    if path.suffix.lower() == ".bvh":
        return _read_bvh(data, str(path))
    return _read_gltf(data, path)


# --- glTF -------------------------------------------------------------------------------

_COMPONENTS = {5120: "b", 5121: "B", 5122: "h", 5123: "H", 5125: "I", 5126: "f"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_NORMALISED = {5121: 255.0, 5123: 65535.0}


def _read_gltf(data: bytes, path: Path) -> Rig:
    source = str(path)

    def fail(message: str) -> ConfigError:
        return ConfigError(f"{source}: {message}")

    if path.suffix.lower() == ".glb":
        document, binary = _split_glb(data, fail)
    else:
        try:
            document = json.loads(data)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise fail(f"not a glTF file (its JSON does not parse: {exc})") from None
        binary = b""
    if not isinstance(document, dict) or not str(document.get("asset", {}).get("version", "")).startswith("2"):
        raise fail("not a glTF 2.0 file (asset.version is not 2.x)")
    buffers = _buffers(document, binary, path, fail)
    try:
        return _gltf_rig(document, buffers, source, fail)
    except (KeyError, IndexError, TypeError, ValueError, struct.error) as exc:
        raise fail(f"a broken glTF document ({type(exc).__name__}: {exc})") from None


def _split_glb(data: bytes, fail) -> tuple[dict, bytes]:
    if len(data) < 20 or data[:4] != b"glTF":
        raise fail("not a .glb file (no glTF header)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise fail(f"a glb of version {version}, expected 2")
    if length > len(data):
        raise fail(f"truncated: its header says {length} bytes, the file has {len(data)}")
    offset, document, binary = 12, None, b""
    while offset + 8 <= length:
        chunk_length, chunk_type = struct.unpack_from("<II", data, offset)
        chunk = data[offset + 8 : offset + 8 + chunk_length]
        if len(chunk) < chunk_length:
            raise fail("truncated: a chunk runs past the end of the file")
        if chunk_type == 0x4E4F534A:  # JSON
            try:
                document = json.loads(chunk)
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise fail(f"its JSON chunk does not parse ({exc})") from None
        elif chunk_type == 0x004E4942:  # BIN
            binary = chunk
        offset += 8 + chunk_length
    if document is None:
        raise fail("has no JSON chunk")
    return document, binary


def _buffers(document: dict, binary: bytes, path: Path, fail) -> list[bytes]:
    out = []
    for k, buffer in enumerate(document.get("buffers", [])):
        uri = buffer.get("uri")
        if uri is None:
            data = binary
        elif uri.startswith("data:"):
            data = base64.b64decode(uri.split(",", 1)[1])
        else:
            try:
                data = (path.parent / uri).read_bytes()
            except OSError as exc:
                raise fail(f"cannot read its buffer {uri} ({exc.strerror})") from None
        if len(data) < buffer.get("byteLength", 0):
            raise fail(f"truncated: buffer {k} has {len(data)} of its {buffer['byteLength']} bytes")
        out.append(data)
    return out


def _accessor(document: dict, buffers: list[bytes], k: int) -> np.ndarray:
    """Returns accessor k as floats, (count, width); normalised integers scaled to 0-1."""
    accessor = document["accessors"][k]
    count, width = accessor["count"], _WIDTH[accessor["type"]]
    component = accessor["componentType"]
    if "bufferView" not in accessor:
        return np.zeros((count, width))
    view = document["bufferViews"][accessor["bufferView"]]
    data = buffers[view.get("buffer", 0)]
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    item = np.dtype(_COMPONENTS[component]).itemsize
    stride = view.get("byteStride") or item * width
    if start + stride * (count - 1) + item * width > len(data):
        raise ValueError(f"accessor {k} runs past the end of its buffer")
    rows = np.ndarray((count, width), np.dtype("<" + _COMPONENTS[component]), data, start, (stride, item))
    values = rows.astype(float)
    if accessor.get("normalized") and component in _NORMALISED:
        values /= _NORMALISED[component]
    return values


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], float).reshape(4, 4).T  # glTF matrices are column-major
    rotation = quat_to_matrix(np.asarray(node.get("rotation", (0.0, 0.0, 0.0, 1.0)), float))  # (x, y, z, w)
    m = np.eye(4)
    m[:3, :3] = rotation * np.asarray(node.get("scale", (1.0, 1.0, 1.0)), float)
    m[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return m


def _gltf_rig(document: dict, buffers: list[bytes], source: str, fail) -> Rig:
    nodes = document.get("nodes", [])
    skins = document.get("skins", [])
    if not skins:
        raise fail("has no skin: a rig needs a skinned skeleton (glTF skins)")
    skin = skins[0]
    joint_nodes = list(skin["joints"])
    parent_of = {child: k for k, node in enumerate(nodes) for child in node.get("children", [])}
    world: dict[int, np.ndarray] = {}

    def world_of(k: int) -> np.ndarray:
        if k not in world:
            parent = parent_of.get(k)
            local = _node_matrix(nodes[k])
            world[k] = local if parent is None else world_of(parent) @ local
        return world[k]

    joint_index = {node: j for j, node in enumerate(joint_nodes)}
    parents = []
    for node in joint_nodes:
        up = parent_of.get(node)
        while up is not None and up not in joint_index:
            up = parent_of.get(up)
        parents.append(-1 if up is None else joint_index[up])
    rest = np.array([world_of(k) for k in joint_nodes])
    root_parents = np.array([world_of(parent_of[k]) if k in parent_of else np.eye(4) for k in joint_nodes])
    names = tuple(nodes[k].get("name") or f"node{k}" for k in joint_nodes)
    if len(set(names)) != len(names):
        raise fail("two joints share a name; name them apart or use unnamed nodes")
    points, point_joints, point_weights = _skinned_points(document, buffers, skin, joint_nodes, rest)
    if not len(points):
        points, point_joints = rest[:, :3, 3], np.arange(len(rest))[:, None].repeat(4, 1)
        point_weights = np.tile([1.0, 0.0, 0.0, 0.0], (len(rest), 1))
    return Rig(
        source=source,
        kind="gltf",
        names=names,
        parents=np.array(parents),
        rest=rest,
        root_parents=root_parents,
        points=points,
        point_joints=point_joints,
        point_weights=point_weights,
        gltf=GltfPayload(document=document, buffers=tuple(buffers), nodes=tuple(joint_nodes)),
    )


def _skinned_points(document, buffers, skin, joint_nodes, rest):
    """Returns the skinned meshes' vertices at rest, (m, 3), and their joints and weights
    (m, 4), in the rig's joint indices."""
    count = len(joint_nodes)
    if "inverseBindMatrices" in skin:
        inverse_bind = _accessor(document, buffers, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    else:
        inverse_bind = np.tile(np.eye(4), (count, 1, 1))
    skinning = rest @ inverse_bind  # (joints, 4, 4): bind space to world at rest
    skins = document.get("skins", [])
    points, joints, weights = [], [], []
    for node in document.get("nodes", []):
        if "mesh" not in node or node.get("skin") is None or skins[node["skin"]] is not skin:
            continue
        for primitive in document["meshes"][node["mesh"]]["primitives"]:
            attributes = primitive.get("attributes", {})
            if not {"POSITION", "JOINTS_0", "WEIGHTS_0"} <= attributes.keys():
                continue
            position = _accessor(document, buffers, attributes["POSITION"])
            joint = _accessor(document, buffers, attributes["JOINTS_0"]).astype(int)
            weight = _accessor(document, buffers, attributes["WEIGHTS_0"])
            if joint.max(initial=0) >= count:
                raise ValueError("a vertex names a joint the skin does not have")
            total = weight.sum(axis=1, keepdims=True)
            weight = np.where(total > 0, weight / np.where(total > 0, total, 1), [1.0, 0.0, 0.0, 0.0])
            homogeneous = np.c_[position, np.ones(len(position))]
            posed = np.einsum("vk,vkij,vj->vi", weight, skinning[joint], homogeneous)[:, :3]
            points.append(posed)
            joints.append(joint)
            weights.append(weight)
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 4), int), np.zeros((0, 4))
    return np.concatenate(points), np.concatenate(joints), np.concatenate(weights)


# --- BVH --------------------------------------------------------------------------------

_BVH_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}


def _read_bvh(data: bytes, source: str) -> Rig:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    tokens = [(number, token) for number, line in enumerate(text.splitlines(), 1) for token in line.split()]
    position = 0

    def fail(message: str, at: int | None = None) -> ConfigError:
        line = tokens[min(at if at is not None else position, len(tokens) - 1)][0] if tokens else 1
        return ConfigError(f"{source}: line {line}: {message}")

    def take(expected: str | None = None) -> str:
        nonlocal position
        if position >= len(tokens):
            raise fail(f"the file ends inside its hierarchy (expected {expected or 'more'})", len(tokens) - 1)
        token = tokens[position][1]
        if expected is not None and token != expected:
            raise fail(f"expected {expected!r}, found {token!r}")
        position += 1
        return token

    def numbers(n: int) -> list[float]:
        out = []
        for _ in range(n):
            token = take()
            try:
                out.append(float(token))
            except ValueError:
                raise fail(f"expected a number, found {token!r}", position - 1) from None
        return out

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_sites: dict[int, list[np.ndarray]] = {}
    if not tokens or tokens[0][1] != "HIERARCHY":
        raise fail("not a BVH file (it does not start with HIERARCHY)", 0)
    take("HIERARCHY")
    take("ROOT")

    def joint(parent: int) -> None:
        name = take()
        if name in names:
            raise fail(f"two joints are named {name!r}", position - 1)
        index = len(names)
        names.append(name)
        parents.append(parent)
        take("{")
        take("OFFSET")
        offsets.append(numbers(3))
        take("CHANNELS")
        count_token = take()
        if not count_token.isdigit():
            raise fail(f"expected a channel count, found {count_token!r}", position - 1)
        listed = tuple(take() for _ in range(int(count_token)))
        unknown = [c for c in listed if c not in _BVH_CHANNELS]
        if unknown:
            raise fail(f"joint {name!r}: unknown channel {unknown[0]!r} (or a wrong channel count)")
        channels.append(listed)
        while True:
            token = take()
            if token == "}":
                return
            if token == "JOINT":
                joint(index)
            elif token == "End":
                take("Site")
                take("{")
                take("OFFSET")
                end_sites.setdefault(index, []).append(np.array(numbers(3)))
                take("}")
            else:
                raise fail(f"expected JOINT, End Site or '}}' in joint {name!r}, found {token!r}", position - 1)

    joint(-1)
    if position >= len(tokens) or tokens[position][1] != "MOTION":
        found = tokens[position][1] if position < len(tokens) else "the end of the file"
        raise fail(f"expected MOTION after the hierarchy, found {found!r}")
    parents_array = np.array(parents)
    offsets_array = np.array(offsets)
    rest = np.tile(np.eye(4), (len(names), 1, 1))
    for j in range(len(names)):
        base = rest[parents[j], :3, 3] if parents[j] >= 0 else np.zeros(3)
        rest[j, :3, 3] = base + offsets_array[j]
    sites = [(j, rest[j, :3, 3] + offset) for j, offsets_j in end_sites.items() for offset in offsets_j]
    points = np.array([rest[j, :3, 3] for j in range(len(names))] + [p for _, p in sites])
    point_joints = np.array(list(range(len(names))) + [j for j, _ in sites])[:, None].repeat(4, 1)
    return Rig(
        source=source,
        kind="bvh",
        names=tuple(names),
        parents=parents_array,
        rest=rest,
        root_parents=np.tile(np.eye(4), (len(names), 1, 1)),
        points=points,
        point_joints=point_joints,
        point_weights=np.tile([1.0, 0.0, 0.0, 0.0], (len(points), 1)),
        bvh=BvhPayload(channels=tuple(channels), offsets=offsets_array, end_sites=end_sites),
    )
