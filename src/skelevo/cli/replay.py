"""``skelevo replay``: one member's whole motion, re-simulated, as qpos per frame (.npz)."""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np

from skelevo.cli import options
from skelevo.errors import ConfigError

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    rp = sub.add_parser(
        "replay", help="re-simulate one member of a run's population and save its motion", parents=[parents["member"]]
    )
    rp.add_argument("--fps", type=float, default=60.0)
    rp.add_argument("--out", required=True, help=".npz file: qpos per frame, fps, rise_start")
    rp.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import experiment
    from skelevo.motion import frames_at
    from skelevo.results import check_writable_file, write_atomic

    member = options.member(args)
    if not 1.0 <= args.fps <= 1000.0:
        raise ConfigError(f"--fps: expected 1..1000, found {args.fps:g}")
    check_writable_file(Path(args.out))
    motion = experiment.replay(args.run_dir, member=member, iteration=args.iteration)
    frames = frames_at(motion, args.fps)
    buffer = io.BytesIO()
    rise_start_s = motion.rise_start * motion.timestep
    np.savez(buffer, qpos=frames, fps=args.fps, rise_start_s=rise_start_s, forces_Ns=motion.forces)
    write_atomic(Path(args.out), buffer.getvalue())
    print(
        f"skelevo: {len(frames)} frames at {args.fps:g} fps, fitness {motion.fitness:.4f}, "
        f"{'standing' if motion.standing else 'not standing'}; wrote {args.out}"
    )
    return EXIT_OK
