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
import pickle
import secrets
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import mujoco
import numpy as np

from skelevo.errors import ConfigError
from skelevo.fitness import Goal
from skelevo.motion import TIME_LAPSE, RunMotions, RunSimulations, replay_run, run_config, time_lapse_from
from skelevo.record import IterationRecord, RunRecord
from skelevo.results import write_atomic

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

WIDTH, FPS = 960, 20.0  # px, frames/s of the video by default; about 0.02 CPU-s a frame with Mesa llvmpipe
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


def finite_floor(model: mujoco.MjModel, cells: int = 16) -> np.ndarray:
    """Returns the size (3,) of a square floor that MuJoCo draws with the very quads of its
    infinite floor, but only the 2 * cells x 2 * cells around the origin (about 32 m
    square, more than the camera sees before the backdrop) instead of 200 x 200.

    MuJoCo draws an infinite plane as a 200 x 200 grid of quads spanning 2.1 zfar (its
    lighting is per vertex), about 0.99 m each here: 160,000 vertices a frame, a third of
    the frame's time with software OpenGL. A finite plane of half-size cells * d whose
    grid is d / 2 gets its grid lines at the same multiples of d (rounded another way),
    so the pictures are the same but for a stray pixel where a body lies on the floor
    (1 px in 2 of the 314 frames of the default run at 480 px; tests/test_render.py)."""
    zfar = model.vis.map.zfar * model.stat.extent  # m, as MuJoCo's makePlane computes it
    step = 2.1 * zfar / (mujoco.mjMAXPLANEGRID - 2)
    d = (2.1 * zfar + 2 * step) / mujoco.mjMAXPLANEGRID  # m, the infinite floor's quad
    return np.array([cells * d, cells * d, d / 2])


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

    def __init__(self, model: mujoco.MjModel, goal: Goal, population: int, width: int, finite: bool = True):
        """model: the one-skeleton model (copied: only visual settings change). finite:
        draw the floor as finite_floor (False: as MuJoCo draws the infinite one; the same
        pixels, slower)."""
        self.population = population
        self.width, self.height = frame_size(width, population)
        model = copy.deepcopy(model)  # visual settings only; the physics model stays as it is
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
        floor = model.geom("floor").id
        model.geom_rgba[floor] = FLOOR_RGBA
        if finite:
            model.geom_size[floor] = finite_floor(model)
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


def label_texts(
    row: IterationRecord, iterations: int, width: int, height: int, stage: str | None = None, fast: bool = False
) -> list:
    """Returns the texts of a picture of one iteration (the iteration, and the stage's name
    in a staged run, and "4x" while the clip plays faster, ``motion.clip_times``; how many
    stand; a legend of the colours; each skeleton's number under it) as (position (x, y)
    px, text, font, RGB) in drawing order."""
    from PIL import Image, ImageDraw

    measure = ImageDraw.Draw(Image.new("L", (1, 1)))  # text widths only
    n = len(row.members)
    size = max(9, round(height * 0.065))  # the text fits above the head boxes
    font = _font(size)
    margin = size // 2
    standing = int(row.standing.sum())
    ink = (20, 20, 20)
    label = (
        f"iteration {row.iteration} of {iterations}" if stage is None else f"{stage}: {row.iteration} of {iterations}"
    )
    if fast:
        label += f"  {TIME_LAPSE}x"
    reached = f"standing {standing}/{n}" if stage is None else f"at goal {standing}/{n}"
    texts = [((margin, margin // 2), label, font, ink), ((width // 3, margin // 2), reached, font, ink)]
    x = width - margin
    for text, rgba in reversed([("best", RED), ("cloned + mutated", GREEN), ("elite", BLUE)]):
        x -= measure.textlength(text, font=font)
        texts.append(((x, margin // 2), text, font, tuple(round(255 * c) for c in rgba[:3])))
        x -= size
    small = _font(max(8, round(size * 0.8)))
    for k in range(n):
        label = str(k + 1)
        centre = (k + 0.5) * width / n - measure.textlength(label, font=small) / 2
        texts.append(((centre, height - 1.3 * small.size), label, small, (255, 255, 255)))
    return texts


def annotate(
    picture: np.ndarray, row: IterationRecord, iterations: int, stage: str | None = None, fast: bool = False
) -> np.ndarray:
    """Returns the picture (height x width x 3 uint8) with the texts of its iteration (of
    stage ``stage``), drawn by Pillow's ImageDraw.text: the reference that Labels is tested against."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(picture)
    draw = ImageDraw.Draw(image)
    for xy, text, font, rgb in label_texts(row, iterations, picture.shape[1], picture.shape[0], stage, fast):
        draw.text(xy, text, fill=rgb, font=font)
    return np.asarray(image)


class Labels:
    """The texts of one iteration's pictures, rasterised once.

    ImageDraw.text rasterises each text into a coverage mask and fills the ink through it;
    rasterising costs more than rendering the frame's text should, and it is the same in
    every frame of an iteration. Here each mask is made once (drawn in white on black) and
    filled through per frame: the same fill with the same mask, so the same pixels."""

    def __init__(
        self,
        row: IterationRecord,
        iterations: int,
        width: int,
        height: int,
        stage: str | None = None,
        fast: bool = False,
    ):
        from PIL import Image, ImageDraw

        self._fills = []
        for xy, text, font, rgb in label_texts(row, iterations, width, height, stage, fast):
            coverage = Image.new("L", (width, height))
            ImageDraw.Draw(coverage).text(xy, text, fill=255, font=font)
            box = coverage.getbbox()
            if box is not None:
                self._fills.append((rgb, box[:2], coverage.crop(box)))

    def draw(self, picture: np.ndarray) -> bytes:
        """Returns the picture (height x width x 3 uint8) with the texts, as its raw RGB bytes."""
        from PIL import Image

        image = Image.fromarray(picture)
        for rgb, corner, mask in self._fills:
            image.paste(rgb, corner, mask)
        return image.tobytes()


@dataclass(frozen=True)
class _Part:
    """What a process needs to render pictures of a run (of one stage): picklable, for the workers."""

    model: mujoco.MjModel
    goal: Goal
    history: tuple[IterationRecord, ...]
    motions: list[np.ndarray]
    motion_of: np.ndarray
    stage: str | None  # the stage's name in a staged run
    fps: float  # of the motions' frames

    @classmethod
    def of(cls, run: RunMotions, stage: str | None) -> _Part:
        return cls(run.scene.model, run.goal, run.history, run.motions, run.motion_of, stage, run.fps)


class _Painter:
    """Renders and labels the pictures of a run's parts (stages) at width px, one
    RowRenderer per part; asked for the pictures in video order."""

    def __init__(self, parts: list[_Part], width: int):
        self.parts, self.width = parts, width
        self._part, self.renderer = None, None
        self._labels: dict[tuple[int, int, bool], Labels] = {}

    def picture(self, p: int, i: int, f: int) -> bytes:
        """Returns frame f (0-based) of iteration i's rise in part p as raw RGB bytes (height x width x 3)."""
        part = self.parts[p]
        if self._part != p:  # the stages follow each other: one renderer at a time
            self.close()
            self._part, self.renderer = p, RowRenderer(part.model, part.goal, part.motion_of.shape[1], self.width)
        renderer = self.renderer
        motions = [part.motions[m] for m in part.motion_of[i]]
        # Played faster from time_lapse_from on; the last frame, the final poses (held, and
        # the film strip's row), is a still.
        fast = time_lapse_from(part.fps) <= f < max(len(m) for m in motions) - 1
        if (p, i, fast) not in self._labels:
            row = part.history[i]
            self._labels[p, i, fast] = Labels(row, len(part.history), renderer.width, renderer.height, part.stage, fast)
        qpos = np.array([m[min(f, len(m) - 1)] for m in motions])
        return self._labels[p, i, fast].draw(renderer.render(qpos, colours(part.history[i])))

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
        self._part, self.renderer = None, None


def _render_worker() -> None:
    """A rendering process (``FramePool``): reads a pickled (parts, width, [(p, i, f), ...])
    from stdin and writes each picture's raw bytes, in order, to stdout; fails with a line on stderr."""
    frames_out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything a library prints goes to stderr, never among the frames
    parts, width, frames = pickle.load(sys.stdin.buffer)
    painter = _Painter(parts, width)
    try:
        for p, i, f in frames:
            frames_out.write(painter.picture(p, i, f))
        frames_out.flush()
    except BrokenPipeError:
        pass  # the parent stopped early (an error of its own, Ctrl-C): nothing to tell
    finally:
        painter.close()


class FramePool:
    """Processes that render a run's pictures (workers), started at once so that they load
    while the parent re-simulates; with one worker, this process renders.

    Each worker is a fresh interpreter (``python -c`` with the parent's import path, so
    that it works whatever the parent's main module is) with its own OpenGL context, and renders every workers-th
    distinct frame; the pictures come back in video order, the same bytes whichever
    process made them (tests/test_render.py compares them)."""

    def __init__(self, workers: int = 1):
        self.workers = max(1, workers)
        self._processes: list[subprocess.Popen] = []
        self._stderr: list = []  # a file per worker: what it says when it fails
        if self.workers == 1:
            return
        # One process per core already: Mesa's rasteriser threads would only contend with them.
        env = {"LP_NUM_THREADS": "0", **os.environ}
        # The parent's import path, so that the worker runs this skelevo (a checkout, a notebook's path).
        start = f"import sys; sys.path[:] = {sys.path!r}; from skelevo.render import _render_worker; _render_worker()"
        command = [sys.executable, "-c", start]
        try:
            for _ in range(self.workers):
                self._stderr.append(tempfile.TemporaryFile())
                pipes = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE, "stderr": self._stderr[-1]}
                self._processes.append(subprocess.Popen(command, env=env, **pipes))
        except BaseException:
            self.close()
            raise

    def frames(self, runs: list[RunMotions], stages: list[str | None], width: int, hold: int):
        """Yields (row of the film strip (0-based), raw RGB bytes (height x width x 3)) for
        each frame of the video in order: run after run (of a staged run: stage after
        stage, named by stages; else one run and [None]), each iteration's rise until its
        slowest skeleton rests, then its final poses for hold more frames."""
        parts = [_Part.of(run, name) for run, name in zip(runs, stages, strict=True)]
        longest = [max(len(part.motions[m]) for m in row) for part in parts for row in part.motion_of]
        rows = [(p, i) for p, part in enumerate(parts) for i in range(len(part.history))]
        distinct = [(p, i, f) for (p, i), n in zip(rows, longest, strict=True) for f in range(n)]
        if self.workers == 1:
            painter = _Painter(parts, width)
            try:
                yield from self._in_order(longest, hold, lambda j: painter.picture(*distinct[j]))
            finally:
                painter.close()
            return
        size = frame_size(width, parts[0].motion_of.shape[1])
        nbytes = size[0] * size[1] * 3
        for k, process in enumerate(self._processes):
            try:
                pickle.dump((parts, width, distinct[k :: self.workers]), process.stdin)
                process.stdin.close()
            except BrokenPipeError:
                pass  # it failed at start; reading from it says why

        def receive(j: int) -> bytes:
            k = j % self.workers
            data = self._processes[k].stdout.read(nbytes)
            if len(data) != nbytes:
                raise RuntimeError(f"a rendering process failed: {self._last_words(k)}")
            return data

        yield from self._in_order(longest, hold, receive)

    def _last_words(self, k: int) -> str:
        status = self._processes[k].wait()
        self._stderr[k].seek(0)
        lines = self._stderr[k].read().decode(errors="replace").strip().splitlines()
        return lines[-1][:200] if lines else f"exit status {status}"

    @staticmethod
    def _in_order(longest: list[int], hold: int, picture):
        j = 0
        for i, n in enumerate(longest):
            for _ in range(n):
                last = picture(j)
                j += 1
                yield i, last
            for _ in range(hold):
                yield i, last

    def close(self) -> None:
        for process in self._processes:
            for pipe in (process.stdin, process.stdout):
                try:
                    pipe.close()
                except BrokenPipeError:
                    pass  # a worker that failed at start: its error is told by _last_words
            try:
                process.wait(5.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for file in self._stderr:
            file.close()
        self._processes, self._stderr = [], []

    def __enter__(self) -> FramePool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def render_run(
    run_dir: Path,
    width: int = WIDTH,
    fps: float = FPS,
    hold: float = 1.0,
    threads: int | None = None,
    progress: TextIO | None = None,
    workers: int | None = None,
    simulations: RunSimulations | None = None,
) -> Rendered:
    """Writes run.mp4 and filmstrip.png into a finished run directory.

    width: px of the video (its height follows from the population). fps: frames per
    second of the video, which plays the motion in real time. hold: seconds each
    iteration's final poses stay on screen. threads: for the re-simulation (default: the
    run's config; 0: one per core). workers: processes that render the frames (default:
    as many as threads); the frames are the same for any number. simulations: the run's,
    to reuse (``motion.RunSimulations``; default: simulated here on threads). A staged run
    plays every stage's iterations in turn. Raises NoOpenGL before any simulation or file
    when there is no OpenGL.
    """
    import imageio_ffmpeg

    probe_gl()
    started = time.perf_counter()
    run_dir = Path(run_dir)
    if threads is None:
        threads = run_config(run_dir).threads
    if workers is None:
        workers = threads or os.cpu_count() or 1
    simulations = simulations or RunSimulations(run_dir, threads)
    stages = RunRecord.load(run_dir).stages
    names = [s.name for s in stages] or [None]
    # Named like write_atomic's temporary files, so that a run directory knows it for a leftover.
    out, tmp = run_dir / "run.mp4", run_dir / f".run.mp4.{secrets.token_hex(4)}.tmp"
    with FramePool(workers) as pool:
        # A staged run: each stage's iterations in turn, each stage with its own scene and goal.
        stage_indices = range(len(stages)) if stages else [None]
        runs = [replay_run(run_dir, fps, stage=k, simulations=simulations) for k in stage_indices]
        held = round(hold * fps)
        plan = [max(len(run.motions[m]) for m in row) + held for run in runs for row in run.motion_of]
        size = frame_size(width, runs[0].motion_of.shape[1])
        bar = Progress(sum(plan), f"skelevo: rendering {out}", progress)
        writer = imageio_ffmpeg.write_frames(
            str(tmp),
            size,
            fps=fps,
            codec="libx264",
            quality=5,
            macro_block_size=2,
            ffmpeg_log_level="error",
            # veryfast: a third less encoding CPU than faster, and a smaller file here (docs/benchmarks.md)
            output_params=["-preset", "veryfast", "-movflags", "+faststart", "-f", "mp4"],
        )
        last: dict[int, bytes] = {}
        try:
            writer.send(None)
            for i, picture in pool.frames(runs, names, width, held):
                writer.send(picture)
                last[i] = picture
                bar.advance()
            writer.close()
            os.replace(tmp, out)
        except BaseException:
            writer.close()
            tmp.unlink(missing_ok=True)
            raise
    rows = [np.frombuffer(last[i], np.uint8).reshape(size[1], size[0], 3) for i in range(len(plan))]
    write_atomic(run_dir / "filmstrip.png", _png(np.vstack(rows)))
    return Rendered(plan, size[0], size[1], fps, time.perf_counter() - started)


def _png(picture: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    # zlib's default level: a sixth of optimize=True's time for a file 5 % larger.
    Image.fromarray(picture).save(buffer, format="PNG", compress_level=6)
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
