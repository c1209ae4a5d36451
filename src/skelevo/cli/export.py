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
    ex.add_argument("--fps", type=int, default=30, help="frames per second, 1 to 240 (default 30)")
    ex.add_argument(
        "--population", action="store_true", help="instead: every member of the iteration, side by side, as one .glb"
    )
    ex.add_argument(
        "--onto", metavar="FILE", help="the rig the run's skeleton was imported from: write <rig>-<task>.glb/.bvh on it"
    )
    ex.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import experiment

    member = options.member(args)
    if args.onto is not None:
        return _onto(args, member)
    done = experiment.export(args.run_dir, member=member, iteration=args.iteration, fps=args.fps,
                             population=args.population)  # fmt: skip
    sizes = ", ".join(f"{path} ({size / 1024:.0f} KiB)" for path, size in done.files.items())
    print(
        f"skelevo: {done.frames} frames at {done.fps} fps, {'standing' if done.standing else 'not all standing'} "
        f"at the end, {done.seconds:.1f} s; wrote {sizes}"
    )
    return EXIT_OK


def _onto(args: argparse.Namespace, member: int | None) -> int:
    from skelevo.errors import ConfigError
    from skelevo.rigs import export_onto

    if member is not None or args.iteration is not None or args.population:
        raise ConfigError("--onto exports the best whole motion; leave out --member, --iteration and --population")
    done = export_onto(args.run_dir, args.onto, fps=args.fps)
    sizes = ", ".join(f"{path} ({size / 1024:.0f} KiB)" for path, size in done.files.items())
    print(
        f"skelevo: {done.frames} frames at {done.fps} fps on {args.onto}; mapped joints within "
        f"{done.joint_error * 1000:.2f} mm of the simulated bones, feet's path +{done.foot_path_added * 1000:.3f} mm; "
        f"{done.seconds:.1f} s; wrote {sizes}"
    )
    return EXIT_OK
