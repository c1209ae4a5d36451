"""Pictures of a run: the video of every iteration and the film strip of the paper's Fig. 3.

Each picture shows the population in a row, numbered left to right as in the paper, and
coloured as in its Fig. 3: red the best of the iteration, green the skeletons replaced by
mutated clones of the best, blue the elite; each skeleton with its boxes B1-B3
(translucent) where the fitness places them. The video plays, for each iteration, every
skeleton's rise from the seated start to its final pose in real time, then holds the
final poses; the film strip is one row per iteration of those final poses.

All skeletons are drawn into one ``mjvScene`` of the one-skeleton model, each shifted
sideways by ``SPACING`` (``mjv_addGeoms``), and rendered by MuJoCo's offscreen renderer,
which needs an OpenGL backend: ``MUJOCO_GL=egl`` (skelevo's default) or ``osmesa``. The
camera is placed so that skeleton k (0-based) of n fills the columns
[k * width / n, (k + 1) * width / n) of the picture. Text is drawn onto the frames with
Pillow (the offscreen renderer draws none). The video is H.264 (yuv420p, moov atom
first, so browsers play it while it loads), encoded by the ffmpeg that imageio-ffmpeg
ships.
"""

from __future__ import annotations

import copy
import functools
import io
import math
import os
import secrets
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import mujoco
import numpy as np

from skelevo.errors import ConfigError
from skelevo.fitness import Goal
from skelevo.motion import RunMotions, replay_run
from skelevo.record import IterationRecord, RunRecord
from skelevo.results import write_atomic
from skelevo.simulation import Scene

GL_HELP = (
    "rendering needs OpenGL: install the Debian packages libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 "
    "(MUJOCO_GL=egl, the default) or libosmesa6 (MUJOCO_GL=osmesa)"
)

# Colours of Fig. 3 (RGBA): the best, those cloned over and mutated, the elite.
RED = (0.86, 0.10, 0.08, 1.0)
GREEN = (0.10, 0.68, 0.16, 1.0)
BLUE = (0.12, 0.30, 0.92, 1.0)
BOX_RGBA = (0.95, 0.95, 0.90, 0.16)  # B1-B3: pale, so that they do not change a skeleton's hue
FLOOR_RGBA = (0.62, 0.62, 0.60, 1.0)
SKY_RGBA = (0.86, 0.88, 0.90, 1.0)  # the backdrop and the fog that blends the floor into it

WIDTH, FPS = 960, 20.0  # px, frames/s of the video by default; about 0.04 CPU-s a frame with Mesa llvmpipe
SPACING = 0.7  # m between neighbouring skeletons, wider than the widest box (B1: 0.5 m)
FOVY = 20.0  # degrees; a long lens, so that the row is seen nearly square on
ELEVATION = -10.0  # degrees; from slightly above, so that the floor box B1 shows
VIEW_BOTTOM, VIEW_TOP = -0.35, 2.4  # m, the heights the picture spans at the row: labels, boxes, text


@dataclass(frozen=True)
class Rendered:
    """What render_run wrote: frames per iteration of the video, its size (px), seconds."""

    frames_per_iteration: list[int]
    width: int
    height: int
    fps: float
    seconds: float


class NoOpenGL(ConfigError):
    """No OpenGL backend for MuJoCo's offscreen renderer."""


def frame_size(width: int, population: int) -> tuple[int, int]:
    """Returns the picture size (width, height), px, both even (yuv420p needs that)."""
    width = 2 * max(1, round(width / 2))
    height = width * (VIEW_TOP - VIEW_BOTTOM) / (population * SPACING)
    return width, 2 * max(1, round(height / 2))


def skeleton_offset(k: int, population: int) -> np.ndarray:
    """Returns where skeleton k (0-based, left to right) stands in the row, (3,) m.
    The camera looks along -x, so +y is to the right."""
    return np.array([0.0, (k - (population - 1) / 2) * SPACING, 0.0])


def colours(row: IterationRecord) -> list[tuple[float, float, float, float]]:
    """Returns the colour of each skeleton of one iteration."""
    out = [BLUE] * len(row.members)
    for i in row.cloned:
        out[i] = GREEN
    out[row.best] = RED
    return out


def probe_gl() -> None:
    """Raises NoOpenGL, saying how to get it, unless MuJoCo can render offscreen here."""
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    try:
        renderer = mujoco.Renderer(model, 16, 16)
    except Exception as exc:  # each backend fails its own way: ImportError, RuntimeError, GL errors
        raise NoOpenGL(f"{GL_HELP} ({os.environ.get('MUJOCO_GL', 'glfw')}: {_first_line(exc)})") from None
    renderer.close()


def _first_line(exc: Exception) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:200]


class RowRenderer:
    """Draws a population of skeletons in a row, with their boxes, into one picture."""

    def __init__(self, scene: Scene, goal: Goal, population: int, width: int):
        self.population = population
        self.width, self.height = frame_size(width, population)
        model = copy.deepcopy(scene.model)  # visual settings only; the physics model stays as it is
        model.vis.global_.fovy = FOVY
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        # Software OpenGL: multisampling costs 3x per frame and finely tessellated
        # capsules cost more again; at this size neither shows.
        model.vis.quality.offsamples = 0
        model.vis.quality.numslices = 12
        model.vis.quality.numstacks = 6
        model.vis.headlight.ambient[:] = 0.45
        model.vis.headlight.diffuse[:] = 0.55
        model.vis.headlight.specular[:] = 0.1
        model.vis.rgba.fog[:] = SKY_RGBA
        model.geom_rgba[model.geom("floor").id] = FLOOR_RGBA
        # At the row's depth, width / population px per SPACING metres (see frame_size).
        distance = (VIEW_TOP - VIEW_BOTTOM) / 2 / math.tan(math.radians(FOVY) / 2)  # m
        # Fog, in multiples of the model's extent from the camera, from just behind the row.
        model.vis.map.fogstart = (distance + 1.0) / model.stat.extent
        model.vis.map.fogend = (distance + 6.0) / model.stat.extent
        self.model = model
        self.data = mujoco.MjData(model)
        self.boxes = goal.boxes
        per_skeleton = model.ngeom + len(self.boxes)  # its geoms and its boxes
        try:
            self._renderer = mujoco.Renderer(model, self.height, self.width, max_geom=population * per_skeleton + 8)
        except Exception as exc:
            raise NoOpenGL(f"{GL_HELP} ({_first_line(exc)})") from None
        scn = self._renderer.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_FOG] = True
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = 0  # the fitness read-out sites are not part of the body
        self.perturb = mujoco.MjvPerturb()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = 180.0, ELEVATION  # looking along -x, at their fronts
        self.camera.distance = distance
        self.camera.lookat[:] = [goal.origin[0], goal.origin[1], (VIEW_TOP + VIEW_BOTTOM) / 2]
        self.backdrop = goal.origin[0] - 6.0  # m, x of the wall behind the row

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> RowRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def render(self, qpos: np.ndarray, rgba: list[tuple[float, float, float, float]]) -> np.ndarray:
        """Returns the picture of each skeleton k at qpos[k] in colour rgba[k].

        qpos: (population x nq). Returns (height x width x 3) uint8.
        """
        model, data, scn = self.model, self.data, self._renderer.scene
        data.qpos[:] = qpos[0]
        mujoco.mj_kinematics(model, data)
        mujoco.mjv_updateScene(model, data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_STATIC, scn)
        self._add_box(np.array([self.backdrop, -50.0, -5.0]), np.array([self.backdrop + 0.1, 50.0, 20.0]), SKY_RGBA)
        for k in range(self.population):
            data.qpos[:] = qpos[k]
            mujoco.mj_kinematics(model, data)
            first = scn.ngeom
            mujoco.mjv_addGeoms(model, data, self.option, self.perturb, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
            offset = skeleton_offset(k, self.population)
            for g in range(first, scn.ngeom):
                scn.geoms[g].pos[:] += offset
                scn.geoms[g].rgba[:] = rgba[k]
                scn.geoms[g].matid = -1
            for lower, upper in self.boxes:
                self._add_box(lower + offset, upper + offset, BOX_RGBA)
        return self._renderer.render()

    def _add_box(self, lower: np.ndarray, upper: np.ndarray, rgba) -> None:
        add_box(self._renderer.scene, lower, upper, rgba)


class Progress:
    """A progress bar on a terminal; a line at each quarter elsewhere (logs)."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None):
        self.total, self.label, self.done = max(1, total), label, 0
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self._shown = -1

    def advance(self, n: int = 1) -> None:
        self.done = min(self.total, self.done + n)
        if self.tty:
            percent = 100 * self.done // self.total
            if percent != self._shown:
                bar = "#" * (percent // 4)
                self.stream.write(f"\r{self.label} [{bar:<25}] {percent:3d}% {self.done}/{self.total}")
                if self.done == self.total:
                    self.stream.write("\n")
                self.stream.flush()
                self._shown = percent
        else:
            quarter = 4 * self.done // self.total
            if quarter != self._shown:
                print(f"{self.label}: {25 * quarter}% ({self.done}/{self.total})", file=self.stream, flush=True)
                self._shown = quarter


@functools.lru_cache(maxsize=8)
def _font(size: int):  # loading a font costs more than drawing a frame's text
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def annotate(picture: np.ndarray, row: IterationRecord, iterations: int, stage: str | None = None) -> np.ndarray:
    """Returns the picture with the iteration (and the stage's name, in a staged run), how
    many stand, a legend of the colours and each skeleton's number under it."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(picture)
    draw = ImageDraw.Draw(image)
    height, width = picture.shape[:2]
    n = len(row.members)
    size = max(9, round(height * 0.065))  # the text fits above the head boxes
    font = _font(size)
    margin = size // 2
    standing = int(row.standing.sum())
    label = (
        f"iteration {row.iteration} of {iterations}" if stage is None else f"{stage}: {row.iteration} of {iterations}"
    )
    draw.text((margin, margin // 2), label, fill=(20, 20, 20), font=font)
    reached = f"standing {standing}/{n}" if stage is None else f"at goal {standing}/{n}"
    draw.text((width // 3, margin // 2), reached, fill=(20, 20, 20), font=font)
    x = width - margin
    for text, rgba in reversed([("best", RED), ("cloned + mutated", GREEN), ("elite", BLUE)]):
        x -= draw.textlength(text, font=font)
        draw.text((x, margin // 2), text, fill=tuple(round(255 * c) for c in rgba[:3]), font=font)
        x -= size
    small = _font(max(8, round(size * 0.8)))
    for k in range(n):
        label = str(k + 1)
        centre = (k + 0.5) * width / n - draw.textlength(label, font=small) / 2
        draw.text((centre, height - 1.3 * small.size), label, fill=(255, 255, 255), font=small)
    return np.asarray(image)


def render_run(
    run_dir: Path,
    width: int = WIDTH,
    fps: float = FPS,
    hold: float = 1.0,
    threads: int | None = None,
    progress: TextIO | None = None,
) -> Rendered:
    """Writes run.mp4 and filmstrip.png into a finished run directory.

    width: px of the video (its height follows from the population). fps: frames per
    second of the video, which plays the motion in real time. hold: seconds each
    iteration's final poses stay on screen. threads: for the re-simulation (default: the
    run's config). Raises NoOpenGL before any simulation or file when there is no OpenGL.
    """
    import imageio_ffmpeg

    probe_gl()
    started = time.perf_counter()
    run_dir = Path(run_dir)
    stages = RunRecord.load(run_dir).stages
    # A staged run: each stage's iterations in turn, each stage with its own scene and goal.
    runs = [replay_run(run_dir, fps, threads=threads, stage=k) for k in range(len(stages))] or [
        replay_run(run_dir, fps, threads=threads)
    ]
    names = [s.name for s in stages] or [None]
    population = runs[0].motion_of.shape[1]
    plans = [[max(len(run.motions[m]) for m in row) + round(hold * fps) for row in run.motion_of] for run in runs]
    # Named like write_atomic's temporary files, so that a run directory knows it for a leftover.
    out, tmp = run_dir / "run.mp4", run_dir / f".run.mp4.{secrets.token_hex(4)}.tmp"
    rows = []
    size = frame_size(width, population)
    bar = Progress(sum(map(sum, plans)), f"skelevo: rendering {out}", progress)
    writer = imageio_ffmpeg.write_frames(
        str(tmp),
        size,
        fps=fps,
        codec="libx264",
        quality=5,
        macro_block_size=2,
        ffmpeg_log_level="error",
        output_params=["-preset", "faster", "-movflags", "+faststart", "-f", "mp4"],
    )
    try:
        writer.send(None)
        for run, plan, name in zip(runs, plans, names, strict=True):
            with RowRenderer(run.scene, run.goal, population, width) as renderer:
                for i, row in enumerate(run.history):
                    last = None
                    for picture in _iteration_pictures(renderer, run, i, plan[i]):
                        last = annotate(picture, row, len(run.history), name) if picture is not None else last
                        writer.send(last.tobytes())
                        bar.advance()
                    rows.append(last)
        writer.close()
        os.replace(tmp, out)
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    write_atomic(run_dir / "filmstrip.png", _png(np.vstack(rows)))
    return Rendered([f for plan in plans for f in plan], size[0], size[1], fps, time.perf_counter() - started)


def _iteration_pictures(renderer: RowRenderer, run: RunMotions, i: int, frames: int):
    """Yields the pictures of iteration i (0-based), then None for each held frame."""
    motions = [run.motions[m] for m in run.motion_of[i]]
    rgba = colours(run.history[i])
    longest = max(len(m) for m in motions)
    for f in range(longest):
        yield renderer.render(np.array([m[min(f, len(m) - 1)] for m in motions]), rgba)
    for _ in range(frames - longest):
        yield None


def _png(picture: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(picture).save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()


def add_box(scn: mujoco.MjvScene, lower: np.ndarray, upper: np.ndarray, rgba) -> None:
    """Adds an axis-aligned box from lower to upper corner (m) to a scene, coloured rgba."""
    mujoco.mjv_initGeom(
        scn.geoms[scn.ngeom],
        mujoco.mjtGeom.mjGEOM_BOX,
        (upper - lower) / 2,
        (upper + lower) / 2,
        np.eye(3).ravel(),
        np.array(rgba, dtype=np.float32),
    )
    scn.ngeom += 1
