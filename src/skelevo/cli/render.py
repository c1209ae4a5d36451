"""``skelevo render``: the video, film strip, fitness plot and report of a finished run."""

from __future__ import annotations

import argparse
import sys

from skelevo.cli import options

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    rd = sub.add_parser(
        "render",
        help="write run.mp4, filmstrip.png, fitness.png and report.html of a run",
        parents=[parents["threads_resimulation"]],
    )
    rd.add_argument("run_dir")
    rd.add_argument("--width", type=options.count, default=960, help="video width, px (default 960; height follows)")
    rd.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20), motion in real time")
    rd.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import experiment

    def say(text: str) -> None:
        print(f"skelevo: {text}", flush=True)

    experiment.render_video(
        args.run_dir, width=args.width, fps=args.fps, threads=args.threads, on_message=say, progress=sys.stderr
    )
    experiment.write_report(args.run_dir, on_message=say)
    return EXIT_OK
