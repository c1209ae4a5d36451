"""The skelevo commands behind "Learn motion", run one after another as child processes so
that Blender's interface stays live. No bpy here: the panel's timer calls ``poll``.

skelevo runs outside Blender (MuJoCo is not among Blender's Python packages); the
extension finds its ``skelevo`` command (a preference, else PATH, else pipx's bin folder)
and drives the same three commands a user would type:

    skelevo skeleton --from RIG.glb [--map MAP.toml] [--mass KG] --sex S --out RIG.skeleton.toml
    skelevo run --config RUN.toml --out RUN --no-render
    skelevo export RUN --onto RIG.glb --fps F

so the motion the extension keys is the one ``skelevo export --onto`` writes.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import subprocess
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

# The panel's tasks: skelevo's shipped ones (`skelevo task --list`; a test keeps them in
# step), then "FILE" for a task file of the user's. (identifier, label, description)
TASKS = (
    ("crouch", "Crouch", "stand up from a deep crouch on the heels (the paper's experiment)"),
    ("floor-sit", "Sitting on the floor", "stand up from sitting on the ground"),
    ("supine", "Lying on the back", "sit up, crouch on hands and feet, stand"),
    ("prone", "Lying face down", "roll onto the back, sit up, crouch, stand"),
    ("chair", "Chair", "stand up from a seat, feet flat on the floor"),
    ("FILE", "Task file...", "a .task.toml file of your own"),
)

# One row of `skelevo run`'s live table: iter, best, cloned, elite, best Psi, standing k/n, diverged.
ROW = re.compile(r"^\s*(\d+)\s+\d+\s.*\s(-?\d+(?:\.\d+)?)\s+(\d+)/(\d+)\s+\d+\s*$")
STAGE = re.compile(r"stage (\d+) of (\d+)")


def find_skelevo(preferred: str = "") -> str | None:
    """Returns the path of the ``skelevo`` command: ``preferred`` (a preference) if given,
    else the one on PATH, else pipx's (~/.local/bin); None if there is none."""
    if preferred:
        path = Path(preferred).expanduser()
        return str(path) if path.is_file() and os.access(path, os.X_OK) else None
    found = shutil.which("skelevo")
    if found:
        return found
    pipx = Path.home() / ".local" / "bin" / "skelevo"
    return str(pipx) if pipx.is_file() else None


def read_bone_map(skeleton_file: Path) -> dict[str, str]:
    """Returns {skelevo bone: rig bone} from a skeleton file written by ``skeleton --from``
    (its [rig.bones] table, in the mapping file's own terms)."""
    with open(skeleton_file, "rb") as file:
        return dict(tomllib.load(file).get("rig", {}).get("bones", {}))


def write_bone_map(path: Path, bones: dict[str, str]) -> None:
    """Writes a ``--map`` file: one [bones] table of skelevo bone = rig bone."""
    lines = ["# The bone map edited in Blender's skelevo panel.", "[bones]"]
    lines += [f'"{bone}" = "{_escaped(joint)}"' for bone, joint in bones.items()]
    path.write_text("\n".join(lines) + "\n")


def task_name(task: str) -> str:
    """A task's name: a shipped task's, or a task file's without .task.toml (as skelevo
    names the files it writes after it)."""
    return Path(task).name.removesuffix(".toml").removesuffix(".task")


def _escaped(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


@dataclass
class Request:
    """What to learn. rig: the armature as a glb; task: a shipped task's name or a task
    file; mass in kg (None: skelevo's default from stature); fps: the scene's frame rate;
    bone_map: {skelevo bone: rig bone} to pass as --map (None: skelevo's own map)."""

    skelevo: str
    rig: Path
    task: str
    seed: int = 0
    population: int = 10
    max_iterations: int = 40
    mass: float | None = None
    sex: str = "male"
    fps: int = 30
    bone_map: dict[str, str] | None = None

    @property
    def work_dir(self) -> Path:
        return self.rig.parent

    @property
    def skeleton_file(self) -> Path:
        return self.work_dir / f"{self.rig.stem}.skeleton.toml"

    @property
    def run_dir(self) -> Path:
        return self.work_dir / "run"

    def skeleton_command(self) -> list[str]:
        command = [
            self.skelevo,
            "skeleton",
            "--from",
            str(self.rig),
            "--sex",
            self.sex,
            "--out",
            str(self.skeleton_file),
        ]
        if self.mass is not None:
            command += ["--mass", f"{self.mass:g}"]
        if self.bone_map:
            map_file = self.work_dir / f"{self.rig.stem}.map.toml"
            write_bone_map(map_file, self.bone_map)
            command += ["--map", str(map_file)]
        return command

    def run_command(self) -> list[str]:
        config = self.work_dir / "run.toml"
        config.write_text(
            f'seed = {self.seed}\nskeleton = "{_escaped(str(self.skeleton_file))}"\ntask = "{_escaped(self.task)}"\n\n'
            f"[evolution]\npopulation = {self.population}\nmax_iterations = {self.max_iterations}\n"
        )
        return [self.skelevo, "run", "--config", str(config), "--out", str(self.run_dir), "--no-render"]

    def export_command(self) -> list[str]:
        return [self.skelevo, "export", str(self.run_dir), "--onto", str(self.rig), "--fps", str(self.fps)]

    def motion_file(self) -> Path:
        """The glb ``export --onto`` wrote: <rig>-<task>.glb in the run directory."""
        return self.run_dir / f"{self.rig.stem}-{task_name(self.task)}.glb"


@dataclass
class Progress:
    """What the panel shows: the step, and the run's stage and last table row; every
    line the commands printed (where a failure's one line is found)."""

    step: str = "starting"
    stage: str = ""
    iteration: int = 0
    best_psi: float | None = None
    standing: int = 0
    population: int = 0
    lines: list[str] = field(default_factory=list)

    def read(self, line: str) -> None:
        self.lines.append(line)
        row, stage = ROW.match(line), STAGE.search(line)
        if row:
            self.iteration, self.best_psi = int(row[1]), float(row[2])
            self.standing, self.population = int(row[3]), int(row[4])
        elif stage:  # "--- stage 2 of 3: crouch ---"
            self.stage, self.iteration, self.best_psi = f"stage {stage[1]}/{stage[2]}", 0, None

    def summary(self) -> str:
        if self.step != "learning" or not self.population:
            return self.step
        psi = f", best Psi {self.best_psi:.4f}" if self.best_psi is not None else ""
        stage = f"{self.stage}, " if self.stage else ""
        return f"{stage}iteration {self.iteration}: {self.standing}/{self.population} stand{psi}"


class Learning:
    """The three commands of a Request, one child process at a time. ``poll()`` (from a
    timer; never blocks) reads their output and starts the next; ``cancel()`` stops the
    one running. ``state``: running, done, failed or cancelled; ``error``: one line."""

    STEPS = (("mapping bones", "skeleton_command"), ("learning", "run_command"), ("exporting", "export_command"))

    def __init__(self, request: Request):
        self.request = request
        self.progress = Progress()
        self.state = "running"
        self.error = ""
        self.all_stand: bool | None = None  # the run's answer: did every skeleton stand?
        self._step = -1
        self._process: subprocess.Popen | None = None
        self._lines: queue.Queue = queue.Queue()
        self._start_next()

    def poll(self) -> bool:
        """Reads what the running command printed; starts the next when it ends. Returns
        whether it is still running."""
        if self.state != "running":
            return False
        self._drain()
        code = self._process.poll()
        if code is None or self._reader.is_alive():
            return True
        self._drain()  # what it printed between the read above and its end
        step = self.STEPS[self._step][0]
        if step == "learning" and code in (0, 1):  # 1: not every skeleton stood; the best is still a motion
            self.all_stand = code == 0
        elif code != 0:
            self.state = "failed"
            errors = [line for line in self.progress.lines if "error" in line.lower()]
            last = (errors or self.progress.lines or [f"exit status {code}"])[-1].strip()
            self.error = f"{step} failed: {last.removeprefix('skelevo: ')}"
            return False
        if self._step + 1 == len(self.STEPS):
            self.state = "done"
            return False
        self._start_next()
        return True

    def wait(self, interval_s: float = 0.1) -> None:
        """Blocks until the commands end (scripts, tests, the operator's execute)."""
        while self.poll():
            time.sleep(interval_s)

    def cancel(self) -> None:
        """Stops the running command (and its children); nothing is handed to Blender."""
        if self.state != "running":
            return
        self.state = "cancelled"
        process = self._process
        if process.poll() is None:
            _stop(process)

    def _drain(self) -> None:
        while True:
            try:
                self.progress.read(self._lines.get_nowait())
            except queue.Empty:
                return

    def _start_next(self) -> None:
        self._step += 1
        step, make = self.STEPS[self._step]
        self.progress.step = step
        command = getattr(self.request, make)()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self._process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
            start_new_session=True,
        )
        self._reader = threading.Thread(target=self._read, args=(self._process.stdout,), daemon=True)
        self._reader.start()

    def _read(self, stream) -> None:
        for line in stream:
            self._lines.put(line.rstrip("\n"))
        stream.close()


def _stop(process: subprocess.Popen) -> None:
    """Terminates a command and, on POSIX, its process group (a Ray backend's workers)."""
    try:
        if os.name == "posix":
            os.killpg(process.pid, signal.SIGTERM)
        else:
            process.terminate()
        process.wait(timeout=5)
    except subprocess.TimeoutExpired:
        if os.name == "posix":
            os.killpg(process.pid, signal.SIGKILL)
        else:
            process.kill()
        process.wait()
    except ProcessLookupError:
        pass
