"""Command line: ``skelevo run``, ``config``, ``evaluate``, ``replay``, ``export``,
``render``, ``view``, ``bench``, ``skeleton``, ``task``; one module per command, each a
thin client of the library (``skelevo.experiment``). Only here are library arguments
spelled as flags: an error about ``member`` reads ``--member`` (``options.flag``).

Exit status: 0 when every skeleton stands, 1 when a run stopped at the iteration limit
without that (result.json is still written), 2 for bad input (one line, no traceback),
130 when interrupted.
"""

from __future__ import annotations

import os
import sys

from skelevo import __version__
from skelevo.cli import bench, config, evaluate, export, options, render, replay, run, skeleton, task, view
from skelevo.errors import ConfigError

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 2, 130
COMMANDS = (run, config, task, skeleton, evaluate, replay, export, render, view, bench)


def _parser() -> options.Parser:
    description = "Skeletons that learn to stand up by evolving impulsive forces."
    parser = options.Parser(prog="skelevo", description=description)
    parser.add_argument("--version", action="version", version=f"skelevo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=options.Parser)
    parents = {
        "experiment": options.experiment_flags(),
        "optimizer": options.optimizer_flag(),
        "threads": options.threads_flag(),
        "threads_default_cores": options.threads_flag("native threads (default: one per core)"),
        "threads_resimulation": options.threads_flag("native threads for the re-simulation"),
        "ray": options.ray_flags(),
        "member": options.member_flags(),
    }
    for command in COMMANDS:
        command.add(sub, parents)
    return parser


class _StdoutThatOutlivesItsReader:
    """Standard output that, once its reader has gone (`skelevo run | head`), discards
    what follows instead of raising: the run goes on and writes its directory."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._discard()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._discard()

    def _discard(self) -> None:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, self._stream.fileno())  # also for the interpreter's last flush
        os.close(devnull)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    if not isinstance(sys.stdout, _StdoutThatOutlivesItsReader) and hasattr(sys.stdout, "fileno"):
        try:
            sys.stdout.fileno()
            sys.stdout = _StdoutThatOutlivesItsReader(sys.stdout)
        except (OSError, ValueError):  # no real file behind it (captured by a test): leave it
            pass
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(argv)
        return args.handler(args, argv)
    except ConfigError as exc:
        print(f"skelevo: error: {exc.describe(options.flag)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("skelevo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`)
        sys.stdout = open(os.devnull, "w")
        return EXIT_OK
    except OSError as exc:  # a file a person named cannot be read or written
        print(f"skelevo: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
