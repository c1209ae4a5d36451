"""BVH (Biovision hierarchy) of a pose track: Y-up, metres, Euler angles in degrees.

The root carries six channels (its world position, then rotation); every other bone
three rotations, rigid ones (clavicles, hip bones) included so that all 20 bones of
Table I appear under their names. The root's OFFSET is zero and its position channels
are absolute, which every reader interprets the same way. Each leaf bone ends in an End
Site at the tip of its geometry (fingertips, toe on the sole, top of the head).

Channel order is chosen per bone: of the six Euler orders, the one whose middle angle
stays farthest from +-90 degrees (gimbal lock) over the whole motion, so the angles are
well conditioned; ``Xrotation Zrotation Yrotation`` means R = Rx Rz Ry (intrinsic).
The angles are unwrapped over time (adding 360 to one leaves the rotation unchanged).
Written for Blender's parser: one item per line, ``Frames: N`` and ``Frame Time: s``.
"""

from __future__ import annotations

import itertools

import numpy as np

from skelevo.exports.pose_track import TO_Y_UP, PoseTrack, quat_to_matrix
from skelevo.skeleton import Geom, Skeleton

AXES = "XYZ"
ORDERS = tuple(itertools.permutations(range(3)))  # (i, j, k): R = Ri Rj Rk


def euler_angles(matrices: np.ndarray, order: tuple[int, int, int]) -> np.ndarray:
    """Returns angles (..., 3) in radians with matrices (..., 3, 3) = Ri(a) Rj(b) Rk(c)."""
    i, j, k = order
    even = 1.0 if order in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    r = matrices
    middle = np.arcsin(np.clip(even * r[..., i, k], -1.0, 1.0))
    first = np.arctan2(-even * r[..., j, k], r[..., k, k])
    last = np.arctan2(-even * r[..., i, j], r[..., i, i])
    return np.stack([first, middle, last], axis=-1)


def best_order(matrices: np.ndarray) -> tuple[int, int, int]:
    """Returns the Euler order whose middle angle keeps farthest from gimbal lock over
    the frames (matrices: frames x 3 x 3)."""
    return min(ORDERS, key=lambda o: float(np.abs(matrices[:, o[0], o[2]]).max()))


def geometry_tip(geom: Geom) -> np.ndarray:
    """Returns the point of a geom farthest out from its bone's joint, in the bone's
    frame (MuJoCo axes, metres): where a leaf bone's End Site goes."""
    if geom.type == "capsule":
        start, end = np.array(geom.fromto[:3]), np.array(geom.fromto[3:])
        return end + geom.size[0] * (end - start) / np.linalg.norm(end - start)
    centre = np.array(geom.pos)
    if geom.type == "sphere":
        return centre + geom.size[0] * centre / np.linalg.norm(centre)
    return centre + np.sign(np.where(np.abs(centre) > 1e-9, centre, 0.0)) * np.array(geom.size)  # box


def bvh_text(track: PoseTrack, skeleton: Skeleton) -> str:
    """Returns the BVH file of a pose track of this skeleton."""
    local = quat_to_matrix(track.local_rotations)  # frames x bones x 3 x 3
    orders = [best_order(local[:, b]) for b in range(len(track.names))]
    lines = ["HIERARCHY"]

    def write_bone(b: int, depth: int) -> None:
        pad = "  " * depth
        kind = "ROOT" if track.parents[b] < 0 else "JOINT"
        offset = np.zeros(3) if track.parents[b] < 0 else track.offsets[b]
        rotations = " ".join(f"{AXES[a]}rotation" for a in orders[b])
        channels = f"6 Xposition Yposition Zposition {rotations}" if track.parents[b] < 0 else f"3 {rotations}"
        lines.extend([f"{pad}{kind} {track.names[b]}", f"{pad}{{", f"{pad}  OFFSET {_numbers(offset)}"])
        lines.append(f"{pad}  CHANNELS {channels}")
        children = [c for c in range(len(track.names)) if track.parents[c] == b]
        for c in children:
            write_bone(c, depth + 1)
        if not children:
            tip = TO_Y_UP @ geometry_tip(skeleton.bone(track.names[b]).geoms[0])
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {_numbers(tip)}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    write_bone(0, 0)
    columns = [track.positions[:, 0]]
    order_of_file = _depth_first(track.parents)
    for b in order_of_file:
        degrees = np.degrees(euler_angles(local[:, b], orders[b]))
        columns.append(np.unwrap(degrees, period=360.0, axis=0))
    motion = np.hstack(columns)
    lines.extend(["MOTION", f"Frames: {track.frames}", f"Frame Time: {1.0 / track.fps:.9f}"])
    lines.extend(_numbers(row) for row in motion)
    return "\n".join(lines) + "\n"


def _depth_first(parents: np.ndarray) -> list[int]:
    """Returns bone indices in the order the hierarchy declares them (depth first)."""
    order, stack = [], [0]
    while stack:
        b = stack.pop()
        order.append(b)
        stack.extend(reversed([c for c in range(len(parents)) if parents[c] == b]))
    return order


def _numbers(values: np.ndarray) -> str:
    return " ".join(f"{v:.6f}" for v in values)
