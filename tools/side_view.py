"""A run's best whole motion seen from the side, one frame every EVERY seconds, in rows.

The pictures in docs/img (supine-side.png, prone-side.png, ...) are made with it, to look
at a motion frame by frame as an animator would:

    .venv/bin/python tools/side_view.py RUN_DIR docs/img/prone-side.png --every 1.0

A staged run shows every stage's best in sequence (``skelevo.replay``'s whole motion);
the camera looks along the body's left-right axis (y) and follows the root sideways, so
the floor's grid shows where the feet slide. Needs OpenGL (EGL offscreen is enough).
"""

from __future__ import annotations

import argparse
import copy
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

from skelevo.motion import replay_members, staged_motion  # noqa: E402
from skelevo.record import RunRecord  # noqa: E402
from skelevo.render import FLOOR_RGBA  # noqa: E402

SKIN_RGBA = (0.93, 0.56, 0.45, 1.0)


def motion_and_model(run_dir: Path):
    """Returns (qpos frames (n x nq), timestep s, MjModel) of a run's best whole motion."""
    if RunRecord.load(run_dir).stages:
        motion, built = staged_motion(run_dir)
    else:  # the best, simulated once with its scene
        replayed = replay_members(run_dir, [None])
        motion, built = replayed.motions[0], replayed.scene.built
    return motion.qpos, motion.timestep, built.model


def side_view(run_dir: Path, every: float = 1.0, width: int = 240, height: int = 320, per_row: int = 12) -> Image.Image:
    """Returns the frames, one every ``every`` s of the motion and its last frame, in rows
    of ``per_row``, each ``width`` x ``height`` px."""
    qpos, timestep, model = motion_and_model(run_dir)
    stride = max(1, round(every / timestep))
    frames = list(range(0, len(qpos), stride))
    if frames[-1] != len(qpos) - 1:
        frames.append(len(qpos) - 1)
    model = copy.deepcopy(model)  # visual settings only
    body = model.geom_bodyid != 0
    model.geom_rgba[body] = SKIN_RGBA
    model.geom_matid[body] = -1
    model.geom_rgba[model.geom("floor").id] = FLOOR_RGBA
    model.vis.headlight.ambient[:] = 0.45
    model.vis.headlight.diffuse[:] = 0.55
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.azimuth, camera.elevation, camera.distance = 90.0, -8.0, 4.2  # from the body's right side
    columns = min(len(frames), per_row)
    rows = -(-len(frames) // columns)
    sheet = Image.new("RGB", (width * columns, height * rows), "black")
    with mujoco.Renderer(model, height, width) as renderer:
        for k, frame in enumerate(frames):
            data.qpos[:] = qpos[frame]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = [data.qpos[0], data.qpos[1], 0.75]
            renderer.update_scene(data, camera)
            picture = Image.fromarray(renderer.render())
            ImageDraw.Draw(picture).text((6, 6), f"{frame * timestep:.1f} s", fill="black")
            sheet.paste(picture, ((k % columns) * width, (k // columns) * height))
    return sheet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("out", type=Path, help="PNG file")
    parser.add_argument("--every", type=float, default=1.0, help="seconds between frames (default 1)")
    parser.add_argument("--width", type=int, default=240, help="px of one frame (default 240)")
    parser.add_argument("--per-row", type=int, default=12, help="frames per row (default 12)")
    args = parser.parse_args()
    side_view(args.run_dir, args.every, args.width, round(args.width * 1.5), args.per_row).save(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
