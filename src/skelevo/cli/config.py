"""``skelevo config``: the default config as TOML, resolved: the shipped defaults with
their task (floor-sit, two stages) applied. Printed resolved, not as ``data/default.toml``:
a file that spelled out the defaults would, given back with ``--config``, override what the
task and its stages set (a user's file wins over them), and run another experiment."""

from __future__ import annotations

import argparse
import sys

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    sub.add_parser("config", help="print the default config as TOML").set_defaults(handler=execute)


HEADER = """\
# skelevo's default experiment, resolved: src/skelevo/data/default.toml (commented) with
# its task applied (src/skelevo/data/tasks/<task>.task.toml), stages included. Given back
# with --config it is the same experiment; edit what you need.
# Units: metres (m), seconds (s), newton-seconds (N·s) for impulses, degrees for angles.
"""


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo.config import load_config

    sys.stdout.write(HEADER + load_config().to_toml())
    return EXIT_OK
