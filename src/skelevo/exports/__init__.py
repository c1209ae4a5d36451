"""Exports: a skeleton's whole motion (lying, seated, rising, standing) as animation files.

``export_motion(run_dir)`` replays the best skeleton of a finished run (or any one, at
any iteration), takes its bone transforms at a fixed frame rate through
``mj_kinematics`` (``pose_track``), and writes ``best.bvh`` and ``best.glb`` into the
run directory. Both are Y-up, in metres, the character facing +Z.
``export_population(run_dir)`` writes a whole iteration side by side as one .glb.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from skelevo.errors import ConfigError
from skelevo.exports.bvh import bvh_text
from skelevo.exports.gltf import Actor, glb_bytes
from skelevo.exports.pose_track import PoseTrack, pose_track
from skelevo.motion import frames_at, replay_members
from skelevo.record import RunRecord
from skelevo.results import write_atomic

FRAME_RATES = (30, 60)  # frames per second the exports offer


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
    if fps not in FRAME_RATES:
        raise ConfigError(f"expected one of {', '.join(map(str, FRAME_RATES))}, found {fps}", field="fps")
    replayed = replay_members(run_dir, members, iteration)
    built = replayed.scene.built
    return [(pose_track(built, frames_at(m, fps), fps), m) for m in replayed.motions], built.skeleton


def export_motion(
    run_dir: Path, member: int | None = None, iteration: int | None = None, fps: int = 30, name: str = "best"
) -> Export:
    """Writes <name>.bvh and <name>.glb of one member's motion (1-based; default the
    best) at an iteration (1-based; default the last) into run_dir."""
    started = time.perf_counter()
    run_dir = Path(run_dir)
    [(track, motion)], bones = motion_tracks(run_dir, [member], iteration, fps)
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
    started = time.perf_counter()
    run_dir = Path(run_dir)
    record = RunRecord.load(run_dir)
    iteration = record.iteration(iteration).iteration
    n = record.population
    tracks, bones = motion_tracks(run_dir, list(range(1, n + 1)), iteration, fps)
    actors = [
        Actor(track, bones, prefix=f"{i + 1}:", shift=((i - (n - 1) / 2) * spacing, 0.0, 0.0))  # left is +X
        for i, (track, _) in enumerate(tracks)
    ]
    frames = max(track.frames for track, _ in tracks)
    standing = all(motion.standing for _, motion in tracks)
    path = run_dir / f"population-{iteration}.glb"
    data = glb_bytes(actors, animation=f"iteration {iteration}")
    write_atomic(path, data)
    return Export(
        files={str(path): len(data)}, frames=frames, fps=fps, standing=standing, seconds=time.perf_counter() - started
    )


__all__ = ["Export", "PoseTrack", "export_motion", "export_population", "motion_tracks"]
