"""Exports: a skeleton's whole motion (lying, seated, rising, standing) as animation files.

``export_motion(run_dir)`` replays the best skeleton of a finished run (or any one, at
any iteration), takes its bone transforms at a fixed frame rate through
``mj_kinematics`` (``pose_track``), and writes ``best.bvh`` and ``best.glb`` into the
run directory. Both are Y-up, in metres, the character facing +Z.
``export_population(run_dir)`` writes a whole iteration side by side as one .glb
(``export_populations``: several iterations, each distinct genome simulated once).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from skelevo.errors import ConfigError
from skelevo.exports.bvh import bvh_text
from skelevo.exports.gltf import Actor, glb_bytes
from skelevo.exports.pose_track import PoseTrack, pose_track
from skelevo.motion import Replayed, RunSimulations, frames_at, replay_members, replay_pairs, staged_motion
from skelevo.record import RunRecord
from skelevo.results import write_atomic

MAX_FPS = 240  # frames per second; the default physics (4 ms steps, 250 Hz) has nothing finer


def check_fps(fps: int) -> None:
    """ConfigError unless ``fps`` is a whole number of frames per second, 1 to MAX_FPS:
    an animation tool's scene rate (24, 25, 30, 60...). Each frame is the nearest physics
    step, at most half a step (2 ms) off."""
    if isinstance(fps, bool) or not isinstance(fps, int) or not 1 <= fps <= MAX_FPS:
        raise ConfigError(f"expected a whole number of frames per second, 1 to {MAX_FPS}, found {fps}", field="fps")


@dataclass(frozen=True)
class Export:
    """What an export wrote: file paths and sizes (bytes), frames, fps, seconds taken."""

    files: dict[str, int]
    frames: int
    fps: int
    standing: bool
    seconds: float


def motion_tracks(run_dir: Path, members: list[int | None], iteration: int | None = None, fps: int = 30):
    """Returns ([(pose track, motion) per member], the skeleton's bones) of some members
    of the population (1-based; None: the best) at an iteration (1-based; default the
    last) of a finished run, replayed in one batch."""
    check_fps(fps)
    replayed = replay_members(run_dir, members, iteration)
    built = replayed.scene.built
    return [(pose_track(built, frames_at(m, fps), fps), m) for m in replayed.motions], built.skeleton


def motion_frames(
    run_dir: Path,
    member: int | None = None,
    iteration: int | None = None,
    fps: int = 30,
    simulations: RunSimulations | None = None,
):
    """Returns (qpos at fps (frames x nq), the built model, the motion) of one member's
    whole motion (1-based; default the best) at an iteration (1-based; default the last);
    of a staged run, the best of each stage in sequence. simulations: the run's, to take
    the motion from rather than simulate it (``motion.RunSimulations``)."""
    check_fps(fps)
    record = RunRecord.load(run_dir)
    if record.polished is not None:
        simulations = None  # the polished best is no genome of the run's iterations: simulated here
    if record.stages:
        if member is not None or iteration is not None:
            raise ConfigError(
                "a staged run exports the best of each stage in sequence; leave out {member} and {iteration}",
                mentions=("member", "iteration"),
            )
        motion, built = staged_motion(run_dir, simulations)
    else:
        replayed = replay_pairs(run_dir, [(iteration, member)], simulations=simulations)
        motion, built = replayed.motions[0], replayed.scene.built
    return frames_at(motion, fps), built, motion


def export_motion(
    run_dir: Path,
    member: int | None = None,
    iteration: int | None = None,
    fps: int = 30,
    name: str = "best",
    simulations: RunSimulations | None = None,
) -> Export:
    """Writes <name>.bvh and <name>.glb of one member's motion (1-based; default the
    best) at an iteration (1-based; default the last) into run_dir; simulations: the
    run's, to take the motion from (the same files)."""
    started = time.perf_counter()
    run_dir = Path(run_dir)
    frames, built, motion = motion_frames(run_dir, member, iteration, fps, simulations)
    track, bones = pose_track(built, frames, fps), built.skeleton
    files = {
        run_dir / f"{name}.bvh": bvh_text(track, bones).encode(),
        run_dir / f"{name}.glb": glb_bytes([Actor(track, bones)]),
    }
    for path, data in files.items():
        write_atomic(path, data)
    return Export(
        files={str(path): len(data) for path, data in files.items()},
        frames=track.frames,
        fps=fps,
        standing=motion.standing,
        seconds=time.perf_counter() - started,
    )


def export_population(run_dir: Path, iteration: int | None = None, fps: int = 30, spacing: float = 1.0) -> Export:
    """Writes population-<iteration>.glb: every skeleton of an iteration (default the
    last) side by side, skeleton 1 on the left seen from the front, spacing metres apart
    along X, all in one animation."""
    iteration = RunRecord.load(Path(run_dir)).iteration(iteration).iteration
    return export_populations(run_dir, [iteration], fps, spacing)[0][0]


def population_shift(k: int, population: int, spacing: float = 1.0) -> tuple[float, float, float]:
    """Returns where skeleton k (0-based) of a population glb stands, Y-up metres: the row
    along X centred on 0, skeleton 1 at -X (on the left seen from the front, +Z)."""
    return ((k - (population - 1) / 2) * spacing, 0.0, 0.0)


def export_populations(
    run_dir: Path,
    iterations: list[int],
    fps: int = 30,
    spacing: float = 1.0,
    threads: int | None = 1,
    simulations: RunSimulations | None = None,
) -> tuple[list[Export], Replayed]:
    """Writes population-<i>.glb of each iteration i (1-based) as ``export_population``
    does, simulating each distinct genome once for all of them on threads native threads
    (None: the run config's), or taking the motions from simulations of the run (the same
    files); returns one Export each and the replay (its scene and goal)."""
    started = time.perf_counter()
    run_dir = Path(run_dir)
    check_fps(fps)
    n = RunRecord.load(run_dir).population
    replayed = replay_pairs(
        run_dir, [(i, k) for i in iterations for k in range(1, n + 1)], threads, simulations=simulations
    )
    built = replayed.scene.built
    tracks_by_motion: dict[int, PoseTrack] = {}  # an elite is the same motion (object) at every iteration it survives

    def track_of(motion) -> PoseTrack:
        if id(motion) not in tracks_by_motion:
            tracks_by_motion[id(motion)] = pose_track(built, frames_at(motion, fps), fps)
        return tracks_by_motion[id(motion)]

    exports = []
    for j, iteration in enumerate(iterations):
        motions = replayed.motions[j * n : (j + 1) * n]
        tracks = [track_of(m) for m in motions]
        actors = [
            Actor(track, built.skeleton, prefix=f"{k + 1}:", shift=population_shift(k, n, spacing))  # left is +X
            for k, track in enumerate(tracks)
        ]
        path = run_dir / f"population-{iteration}.glb"
        data = glb_bytes(actors, animation=f"iteration {iteration}")
        write_atomic(path, data)
        exports.append(
            Export(
                files={str(path): len(data)},
                frames=max(track.frames for track in tracks),
                fps=fps,
                standing=all(m.standing for m in motions),
                seconds=time.perf_counter() - started,
            )
        )
    return exports, replayed


__all__ = [
    "Export",
    "PoseTrack",
    "export_motion",
    "export_population",
    "export_populations",
    "motion_tracks",
    "population_shift",
]
