"""Flags that several commands share, defined once (argparse parent parsers), and how a
library argument is spelled as a flag."""

from __future__ import annotations

import argparse
import sys
from typing import get_args

from skelevo.config import OptimizerName
from skelevo.errors import ConfigError

MAX_THREADS = 1024  # as the config's threads


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line and exit 2, as for every bad input
        raise ConfigError(message)


_FLAGS = {"from_dir": "--from", "map_file": "--map"}  # library arguments whose flag is not their name


def flag(field: str) -> str:
    """Returns the flag that sets a library argument: "batch_size" -> "--batch-size"."""
    return _FLAGS.get(field, "--" + field.replace("_", "-"))


def _whole_number(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, found {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected a number >= {minimum}, found {value}")
    return value


def non_negative_int(text: str) -> int:
    return _whole_number(text, 0)


def count(text: str) -> int:
    return _whole_number(text, 1)


def threads(text: str) -> int:
    value = _whole_number(text, 0)
    if value > MAX_THREADS:
        raise argparse.ArgumentTypeError(f"expected at most {MAX_THREADS} threads, found {value}")
    return value


def _parent() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(add_help=False)


def experiment_flags() -> argparse.ArgumentParser:
    """--config, --skeleton (a body), --task: which experiment."""
    parent = _parent()
    parent.add_argument("--config", help="TOML file; keys it does not set keep their defaults")
    parent.add_argument("--skeleton", help="a shipped skeleton name or a .skeleton.toml file")
    parent.add_argument("--task", help="a shipped task name or a .task.toml file (see `skelevo task --list`)")
    return parent


def optimizer_flag() -> argparse.ArgumentParser:
    parent = _parent()
    parent.add_argument("--optimizer", choices=get_args(OptimizerName), help="default: the config's (paper)")
    return parent


def threads_flag(help: str = "native threads (0: one per core)") -> argparse.ArgumentParser:
    parent = _parent()
    parent.add_argument("--threads", type=threads, help=help)
    return parent


def ray_flags() -> argparse.ArgumentParser:
    """--address, --workers of a Ray cluster."""
    parent = _parent()
    parent.add_argument("--address", help="ray: auto or HOST:PORT of a running cluster (default: a private local one)")
    parent.add_argument("--workers", type=count, help="ray: workers, one CPU each (default: every CPU)")
    return parent


def _deprecated_member(text: str) -> int:
    try:
        return non_negative_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"a member of the population is --member N; the run's skeleton (body) is its own, found {text!r}"
        ) from None


def member_flags() -> argparse.ArgumentParser:
    """RUN_DIR, --member N and --iteration N: one skeleton of a finished run's population."""
    parent = _parent()
    parent.add_argument("run_dir")
    parent.add_argument("--member", type=non_negative_int, help="1-based, as the table numbers (default: the best)")
    parent.add_argument("--skeleton", type=_deprecated_member, dest="skeleton_index", help=argparse.SUPPRESS)
    parent.add_argument("--iteration", type=non_negative_int, help="1-based (default: the last)")
    return parent


def member(args: argparse.Namespace) -> int | None:
    """Returns the member a command names, saying on stderr that --skeleton N (the old
    spelling, kept for one release) is deprecated."""
    if args.skeleton_index is None:
        return args.member
    if args.member is not None:
        raise ConfigError("give --member only (--skeleton N is its deprecated spelling)")
    print(
        f"skelevo: --skeleton {args.skeleton_index} is deprecated here (it will mean a body): "
        f"use --member {args.skeleton_index}",
        file=sys.stderr,
        flush=True,
    )
    return args.skeleton_index
