"""``skelevo export``: a member's whole motion as best.bvh and best.glb, or the population."""

from __future__ import annotations

import argparse

from skelevo.cli import options

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    ex = sub.add_parser(
        "export",
        help="write a member's whole motion as best.bvh and best.glb in the run directory",
        parents=[parents["member"]],
    )
    ex.add_argument("--fps", type=int, choices=(30, 60), default=30)
    ex.add_argument(
        "--population", action="store_true", help="instead: every member of the iteration, side by side, as one .glb"
    )
    ex.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import experiment

    member = options.member(args)
    done = experiment.export(args.run_dir, member=member, iteration=args.iteration, fps=args.fps,
                             population=args.population)  # fmt: skip
    sizes = ", ".join(f"{path} ({size / 1024:.0f} KiB)" for path, size in done.files.items())
    print(
        f"skelevo: {done.frames} frames at {done.fps} fps, {'standing' if done.standing else 'not all standing'} "
        f"at the end, {done.seconds:.1f} s; wrote {sizes}"
    )
    return EXIT_OK
