"""``skelevo config``: the default config as TOML, with units."""

from __future__ import annotations

import argparse
import sys

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    sub.add_parser("config", help="print the default config as TOML").set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo.config import default_config_text

    sys.stdout.write(default_config_text())
    return EXIT_OK
