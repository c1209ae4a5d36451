"""The run directory's lifecycle: start a new run, continue an interrupted one, never
overwrite anything silently.

A run directory holds ``config.toml``, ``skeleton.toml``, ``seated_state.npy`` (and, for a
task with ``[start]``, ``start_pose.json``: the start found for the body), the
checkpoint of the last finished iteration (``checkpoint.json``) and, once the run is
over, ``result.json``. Every file is written atomically, so a run killed at any moment
(even ``kill -9``) leaves at worst a stray temporary file, which is removed on resume.
"""

from __future__ import annotations

import json
import re
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from skelevo.config import Config, load_config, stage_config, with_overrides
from skelevo.errors import ConfigError
from skelevo.record import RunRecord
from skelevo.results import jsonable, write_atomic, write_json, write_npy
from skelevo.skeleton import skeleton_text

START_POSE = "start_pose.json"
"""The start found for a task's ``[start]``: angles, contact heights, tries."""

# What results.write_atomic leaves behind when killed mid-write: ".NAME.XXXXXXXX.tmp".
_STRAY = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")


def _entries(out: Path) -> list[Path]:
    """Returns the directory's entries other than temporary files of interrupted writes."""
    return [p for p in out.iterdir() if not _STRAY.match(p.name)]


def _first_difference(a: dict, b: dict, prefix: str = "") -> str:
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            if isinstance(a.get(key), dict) and isinstance(b.get(key), dict):
                return _first_difference(a[key], b[key], f"{prefix}{key}.")
            return f"{prefix}{key}"
    return ""


# What a run writes at its end, written again when a run that ran out of iterations goes on.
ENDINGS = ("result.json", "run.mp4", "filmstrip.png", "fitness.png", "report.html", "best.bvh", "best.glb",
           "population-*.glb")  # fmt: skip
# What a run writes besides its defining files (config.toml, skeleton.toml, seated state).
OUTPUTS = ("checkpoint.json", "bone_screen.json", "stage-*.checkpoint.json", "stage-*-start.npy", *ENDINGS)


def stored_config(run_dir: Path, threads: int | None = None) -> Config:
    """Returns the config of a run directory (``threads`` replaced when given)."""
    path = Path(run_dir) / "config.toml"
    if not path.is_file():
        raise ConfigError(f"{run_dir}: not a run directory (no config.toml)")
    config = load_config(path, whole=True)
    return config if threads is None else with_overrides(config, {"threads": threads}, "threads")


def iteration_limit(config: Config) -> int:
    """Returns the most iterations the config lets a run (of a staged config: one stage) take."""
    stages = [stage_config(config, k).evolution.max_iterations for k in range(len(config.stages))]
    return max([config.evolution.max_iterations, *stages])


def go_on(run_dir: Path, config: Config, max_iterations: int) -> Config:
    """Returns the run's stored config with the iteration limit raised to ``max_iterations``
    (every stage's too) and writes it as the run's config.toml, so that resuming carries
    the evolution on from where the limit stopped it, as one run with that limit would
    have gone (the checkpoints do not depend on the limit: ``checkpoint.config_digest``).
    Removes what the run wrote at its end (``ENDINGS``); the run writes it again.

    Raises ConfigError (field "max_iterations") unless the limit is above every stage's,
    or when the run already succeeded (it would end the same)."""
    limit = iteration_limit(config)
    if max_iterations <= limit:
        raise ConfigError(
            f"the run's limit is already {limit} iterations; give more to go on",
            field="max_iterations",
            value=max_iterations,
        )
    try:
        succeeded = RunRecord.load(run_dir).success
    except ConfigError:  # none yet (interrupted), or unreadable: written again
        succeeded = False
    if succeeded:
        raise ConfigError(
            "the run succeeded; more iterations would not change it", field="max_iterations", value=max_iterations
        )
    from skelevo.checkpoint import CHECKPOINT, config_digest, saved_digest
    from skelevo.stages import checkpoint_name

    written = [(CHECKPOINT, config)] if not config.stages else []
    written += [(checkpoint_name(k), stage_config(config, k)) for k in range(len(config.stages))]
    for name, part in written:
        digest = saved_digest(run_dir / name)
        if digest is not None and digest != config_digest(part):
            raise ConfigError(
                f"{run_dir / name} was written by a skelevo that could not go on with more iterations; "
                "resume the run as it is",
                field="max_iterations",
                value=max_iterations,
            )
    config = with_overrides(config, {"evolution": {"max_iterations": max_iterations}}, "max_iterations")
    write_atomic(run_dir / "config.toml", config.to_toml().encode())
    for pattern in ENDINGS:
        for path in run_dir.glob(pattern):
            path.unlink(missing_ok=True)
    return config


def choose(out: Path, config: Config, force: bool) -> bool:
    """Returns whether ``out`` holds a run of ``config`` to resume (False: start afresh).

    Raises ConfigError (field "out") if ``out`` is a file, or a non-empty directory that
    is not a run of the same config (unless ``force``: then the old run's progress is
    discarded).
    """
    if out.exists() and not out.is_dir():
        raise ConfigError("exists and is not a directory", field="out", value=out)
    if not out.is_dir() or not _entries(out):
        return False
    if (out / "config.toml").is_file():
        try:
            previous = stored_config(out)
        except ConfigError:
            previous = None
        if previous is not None:
            difference = _first_difference(
                previous.model_dump(exclude={"threads"}), config.model_dump(exclude={"threads"})
            )
            if not difference and not force:
                return True
            if not force:
                raise ConfigError(
                    f"holds a run of another config ({difference} differs); "
                    "use another directory, or {force} to start afresh there",
                    field="out",
                    value=out,
                    mentions=("force",),
                )
    if not force:
        raise ConfigError(
            "directory is not empty and holds no run to resume (use {force} to write into it)",
            field="out",
            value=out,
            mentions=("force",),
        )
    for pattern in OUTPUTS:  # what a fresh run must not mistake for its own
        for path in out.glob(pattern):
            if path.is_file():
                path.unlink()
    return False


def make_dir(out: Path) -> None:
    """Makes the run directory (and its parents); raises ConfigError (field "out") when
    it cannot be written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot write there ({exc.strerror})", field="out", value=out) from None


def start(out: Path, config: Config, seated_state: np.ndarray, resuming: bool, found_start: dict | None = None) -> None:
    """Writes the files that define the run; when resuming, checks the directory's copies
    describe the same run (same skeleton, same seated state from this MuJoCo). found_start:
    the start found for a task's ``[start]`` (``FoundPose.record()``), written as
    ``start_pose.json`` and checked like the seated state."""
    for stray in out.iterdir():
        if _STRAY.match(stray.name):
            stray.unlink(missing_ok=True)
    skeleton = skeleton_text(config.skeleton)
    if resuming:
        stored = out / "skeleton.toml"
        if stored.is_file() and stored.read_text() != skeleton:
            raise ConfigError(f"{stored}: the skeleton changed since the run started; cannot resume")
        if (out / "seated_state.npy").is_file():
            check_stored_state(out / "seated_state.npy", seated_state, "the seated state", "cannot resume")
        if found_start is not None and (out / START_POSE).is_file():
            check_found_start(out, found_start, "cannot resume")
    write_atomic(out / "config.toml", config.to_toml().encode())
    write_atomic(out / "skeleton.toml", skeleton.encode())
    write_npy(out / "seated_state.npy", seated_state)
    if found_start is not None:
        write_json(out / START_POSE, found_start)
    else:
        (out / START_POSE).unlink(missing_ok=True)


def check_stored_state(path: Path, state: np.ndarray, what: str, consequence: str) -> None:
    """Raises ConfigError (ending in ``consequence``) unless the .npy file ``path`` holds
    exactly ``state`` (a start state this MuJoCo computes: ``what`` names it)."""
    try:
        stored = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc}); {consequence}") from None
    if stored.shape != state.shape or not np.array_equal(stored, state):
        raise ConfigError(f"{path}: differs from {what} this MuJoCo computes; {consequence}")


def check_found_start(run_dir: Path, found_start: dict, consequence: str) -> None:
    """Raises ConfigError (ending in ``consequence``) unless the run directory's
    ``start_pose.json`` is the start found now."""
    path = Path(run_dir) / START_POSE
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc}); {consequence}") from None
    if stored != jsonable(found_start):
        raise ConfigError(f"{path}: differs from the start pose found now; {consequence}")


@contextmanager
def interrupts_as_keyboard_interrupt() -> Iterator[None]:
    """Within this block SIGTERM acts like Ctrl-C (KeyboardInterrupt), so a run stopped
    either way finishes its current write and says how to resume."""

    def _raise(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
