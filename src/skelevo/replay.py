"""Replaying a skeleton's motion exactly from a run directory.

A run directory holds the config used (``config.toml``), the seated start state
(``seated_state.npy``) and every skeleton's forces (``result.json``). The simulation is
deterministic and independent of batch and thread, so simulating the same forces from
the same state gives the same motion, bit for bit (same MuJoCo version and machine).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skelevo.config import Config, load_config
from skelevo.errors import ConfigError
from skelevo.evaluator import Evaluator, evaluate


@dataclass(frozen=True)
class Motion:
    """A whole motion at the physics timestep.

    qpos: (frames x nq): the scripted lying-to-seated motion, then the evolved rise
    until settled. rise_start: index of the first frame of the rise. timestep: s.
    """

    qpos: np.ndarray
    rise_start: int
    timestep: float
    forces: np.ndarray
    fitness: float
    standing: bool


def load_result(run_dir: Path) -> dict:
    """Returns result.json of a run directory, or raises ConfigError saying what is wrong."""
    path = Path(run_dir) / "result.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{run_dir}: no result.json (not a finished run directory)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc})") from None


def run_config(run_dir: Path) -> Config:
    """Returns the config a run used, with the skeleton file stored beside it (the
    skeleton as it was when the run was made)."""
    config = load_config(Path(run_dir) / "config.toml")
    if (Path(run_dir) / "skeleton.toml").is_file():
        config = config.model_copy(update={"skeleton": str(Path(run_dir) / "skeleton.toml")})
    return config


def replay(run_dir: Path, skeleton: int | None = None, iteration: int | None = None) -> Motion:
    """Returns the motion of one skeleton (1-based; default the best) at an iteration
    (1-based; default the last) of a finished run."""
    run_dir = Path(run_dir)
    result = load_result(run_dir)
    history = result["history"]
    iteration = len(history) if iteration is None else iteration
    if not 1 <= iteration <= len(history):
        raise ConfigError(f"--iteration {iteration}: the run has iterations 1..{len(history)}")
    row = history[iteration - 1]
    index = row["best"] if skeleton is None else skeleton
    if not 1 <= index <= len(row["skeletons"]):
        raise ConfigError(f"--skeleton {index}: the run has skeletons 1..{len(row['skeletons'])}")
    record = row["skeletons"][index - 1]
    config = run_config(run_dir)
    try:
        stored = np.load(run_dir / "seated_state.npy", allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{run_dir}: cannot read seated_state.npy ({exc})") from None
    with Evaluator(config, threads=1) as evaluator:
        scene = evaluator.scene
        if stored.shape != scene.seated_state.shape or not np.array_equal(stored, scene.seated_state):
            raise ConfigError(f"{run_dir}: the seated state differs from the one this MuJoCo regenerates")
        forces = np.array(record["forces_Ns"], dtype=float)[None, :]
        if forces.shape[1] != scene.plan.size:
            n, size = forces.shape[1], scene.plan.size
            raise ConfigError(f"{run_dir}: result.json has {n} forces per skeleton, the config {size} active bones")
        fitness, outcome = evaluate(evaluator.simulator, evaluator.goal, forces, keep_trajectory=True)
    nq = scene.model.nq
    rise = outcome.trajectory[0][:, 1 : 1 + nq]
    return Motion(
        qpos=np.vstack([scene.script, rise]),
        rise_start=len(scene.script),
        timestep=scene.timestep,
        forces=forces[0],
        fitness=float(fitness.psi[0]),
        standing=bool(fitness.standing[0]),
    )


def frames_at(motion: Motion, fps: float) -> np.ndarray:
    """Returns the motion's qpos resampled at fps (nearest physics step), (frames x nq)."""
    stride = max(1, int(round(1.0 / (fps * motion.timestep))))
    frames = motion.qpos[::stride]
    if (len(motion.qpos) - 1) % stride:
        frames = np.vstack([frames, motion.qpos[-1:]])
    return frames
