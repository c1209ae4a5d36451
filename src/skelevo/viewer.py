"""An interactive look at a run: one skeleton's motion in MuJoCo's viewer, over and over.

The viewer (``mujoco.viewer``, GLFW) needs a display. Without one it is said in one line
before any work: ``launch_passive`` would otherwise wait forever for a window that never
opens.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from skelevo.errors import ConfigError
from skelevo.motion import frames_at, replay_members

FPS = 60.0  # frames per second of the playback, in real time


class NoDisplay(ConfigError):
    """No display for an interactive window."""


def check_display() -> None:
    """Raises NoDisplay unless a GLFW window can open here."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplay("no display (DISPLAY and WAYLAND_DISPLAY are unset); skelevo render makes a video instead")
    import glfw

    reporting, glfw.ERROR_REPORTING = glfw.ERROR_REPORTING, "ignore"  # asked for below, not warned
    try:
        window = None
        if glfw.init():
            glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
            window = glfw.create_window(16, 16, "skelevo", None, None)
        if not window:
            _, description = glfw.get_error()
            reason = description.decode(errors="replace") if description else "GLFW could not open a window"
            raise NoDisplay(f"cannot open a window on this display ({reason})")
        glfw.destroy_window(window)
        glfw.default_window_hints()  # the viewer's own window is to be seen
    finally:
        glfw.ERROR_REPORTING = reporting


def view(run_dir: Path, member: int | None = None, iteration: int | None = None) -> None:
    """Plays one member's whole motion (lying, seated, rising, standing; 1-based, default
    the best of the last iteration) with its boxes B1-B3 until the window is closed."""
    check_display()
    import mujoco
    import mujoco.viewer

    from skelevo.render import BOX_RGBA, add_box

    replayed = replay_members(run_dir, [member], iteration)
    frames = frames_at(replayed.motions[0], FPS)
    model, goal = replayed.scene.model, replayed.goal
    data = mujoco.MjData(model)
    with mujoco.viewer.launch_passive(model, data) as handle:
        handle.cam.lookat[:] = [goal.origin[0], goal.origin[1], 0.8]  # the body, from the front left
        handle.cam.distance, handle.cam.azimuth, handle.cam.elevation = 4.0, 150.0, -15.0
        scn = handle.user_scn
        for lower, upper in goal.boxes:
            add_box(scn, lower, upper, BOX_RGBA)
        frame = 0
        while handle.is_running():
            started = time.perf_counter()
            with handle.lock():
                data.qpos[:] = frames[frame]
                mujoco.mj_forward(model, data)
            handle.sync()
            frame = (frame + 1) % len(frames)
            time.sleep(max(0.0, 1.0 / FPS - (time.perf_counter() - started)))
