"""The pose track: every bone's transform at every frame, Y-up, shared by the writers.

MuJoCo is Z-up (x forward, y to the body's left); animation files are Y-up. The change
of axes is the proper rotation ``TO_Y_UP``: Y-up X = MuJoCo y (left), Y = z (up),
Z = x (forward), so the character faces +Z, as glTF and most BVH files expect.

Every bone's frame sits at its proximal joint and is aligned with the world in the
standing reference pose, so the rest pose has no rotations: a bone's rest transform is
its offset, and its local rotation at a frame is its parent's world rotation inverted
times its own, read from MuJoCo's ``xquat`` after ``mj_kinematics``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from skelevo.model import BuiltModel

TO_Y_UP = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # Y-up vector = TO_Y_UP @ MuJoCo vector


@dataclass(frozen=True)
class PoseTrack:
    """A skeleton's motion as bone transforms, Y-up, metres; frames at 1 / fps.

    names: (bones,) in Table I order; parents: (bones,) index of each bone's parent, -1
    for the root; offsets: (bones x 3) rest position in the parent's frame (the root's
    in the world). positions: (frames x bones x 3) world position of each bone's joint.
    local_rotations: (frames x bones x 4) rotation relative to the parent (the root's:
    its world rotation), unit quaternions (x, y, z, w), sign-continuous frame to frame.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    fps: float
    positions: np.ndarray
    local_rotations: np.ndarray

    @property
    def frames(self) -> int:
        return len(self.positions)

    @property
    def times(self) -> np.ndarray:
        """Returns each frame's time in seconds from the start of the motion, (frames,)."""
        return np.arange(self.frames) / self.fps


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Returns the Hamilton products a b of quaternions (w, x, y, z), shapes (..., 4)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _y_up_xyzw(wxyz: np.ndarray) -> np.ndarray:
    """Returns MuJoCo quaternions (w, x, y, z) as Y-up quaternions (x, y, z, w): a proper
    change of axes rotates the quaternion's vector part and keeps w."""
    wxyz = wxyz / np.linalg.norm(wxyz, axis=-1, keepdims=True)
    return np.concatenate([wxyz[..., 1:] @ TO_Y_UP.T, wxyz[..., :1]], axis=-1)


def _sign_continuous(quats: np.ndarray) -> np.ndarray:
    """Returns quats (frames x bones x 4) with each frame's sign chosen nearest the
    previous frame's (q and -q are the same rotation; interpolation needs the near one)."""
    out = quats.copy()
    for f in range(1, len(out)):
        flip = np.sum(out[f] * out[f - 1], axis=-1) < 0
        out[f, flip] *= -1
    return out


def pose_track(built: BuiltModel, qpos: np.ndarray, fps: float) -> PoseTrack:
    """Returns the bone transforms of each qpos row (frames x nq) through mj_kinematics."""
    model, skeleton = built.model, built.skeleton
    data = mujoco.MjData(model)
    ids = built.body_ids
    xpos = np.empty((len(qpos), len(ids), 3))
    xquat = np.empty((len(qpos), len(ids), 4))
    for f, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        xpos[f] = data.xpos[ids]
        xquat[f] = data.xquat[ids]
    names = tuple(b.name for b in skeleton.bones)
    parents = np.array([-1 if b.parent is None else names.index(b.parent) for b in skeleton.bones])
    parent_quat = np.where(parents[None, :, None] >= 0, xquat[:, parents], [1.0, 0.0, 0.0, 0.0])
    conjugate = parent_quat * [1.0, -1.0, -1.0, -1.0]
    local = quat_multiply(conjugate, xquat)
    return PoseTrack(
        names=names,
        parents=parents,
        offsets=np.array([b.offset for b in skeleton.bones]) @ TO_Y_UP.T,
        fps=float(fps),
        positions=xpos @ TO_Y_UP.T,
        local_rotations=_sign_continuous(_y_up_xyzw(local)),
    )


def quat_to_matrix(xyzw: np.ndarray) -> np.ndarray:
    """Returns rotation matrices (..., 3, 3) of unit quaternions (..., 4) in (x, y, z, w)."""
    x, y, z, w = np.moveaxis(xyzw, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )
