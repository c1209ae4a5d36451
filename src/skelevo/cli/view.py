"""``skelevo view``: one member's motion in MuJoCo's interactive viewer."""

from __future__ import annotations

import argparse
from pathlib import Path

from skelevo.cli import options

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    vw = sub.add_parser(
        "view", help="replay one member of a run in MuJoCo's interactive viewer", parents=[parents["member"]]
    )
    vw.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo.viewer import view

    view(Path(args.run_dir), options.member(args), args.iteration)
    return EXIT_OK
