"""``skelevo run``: the paper's experiment (or a config's), printed as the iteration table."""

from __future__ import annotations

import argparse
import sys

from skelevo.cli import options
from skelevo.errors import ConfigError

EXIT_OK, EXIT_NOT_ALL_STANDING, EXIT_INTERRUPTED = 0, 1, 130
_STORED = ("config", "seed", "polish", "optimizer", "out", "skeleton", "task", "auto_bones", "force")


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    run = sub.add_parser(
        "run",
        help="run the paper's experiment (or a config's)",
        parents=[parents["experiment"], parents["optimizer"], parents["threads"], parents["ray"]],
    )
    run.add_argument("--seed", type=options.non_negative_int)
    run.add_argument("--out", help="run directory (default: runs/<date>-<time>-seed<N>)")
    run.add_argument(
        "--max-iterations",
        type=options.count,
        help="the iteration limit; with --resume, a run that ran out of iterations goes on to this many",
    )
    run.add_argument("--polish", type=options.non_negative_int, help="iterations after success that lower the help")
    run.add_argument("--force", action="store_true", help="start afresh in a non-empty --out directory")
    run.add_argument("--resume", metavar="DIR", help="continue the interrupted run in DIR (with its config)")
    run.add_argument("--no-render", action="store_true", help="skip the video and film strip (plots and report stay)")
    run.add_argument("--no-export", action="store_true", help="skip best.bvh and best.glb")
    run.add_argument("--backend", default="threads", help="threads (this process, default) or ray")
    run.add_argument("--batch-size", type=options.count, help="ray: genomes per call to a worker")
    run.add_argument("--auto-bones", action="store_true", help="choose the active bones by a sensitivity screen")
    run.set_defaults(handler=execute)


def resume_hint(out) -> str:
    """Returns the command that continues the run in ``out``."""
    return f"skelevo run --resume {out}"


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import experiment
    from skelevo.results import TABLE_HEADER, print_row

    chosen = {
        "resume": args.resume,
        "threads": args.threads,
        "backend": args.backend,
        "address": args.address,
        "workers": args.workers,
        "batch_size": args.batch_size,
        "render": not args.no_render,
        "export": not args.no_export,
    }
    if args.resume:
        stored = {key: getattr(args, key) for key in _STORED}  # None or False: not given
        given = [options.flag(key) for key, value in stored.items() if value is not None and value is not False]
        if given:
            raise ConfigError(f"--resume: the run keeps its own config; drop {', '.join(given)}")
        config, source = None, None
        chosen["max_iterations"] = args.max_iterations
    else:
        overrides = {"seed": args.seed, "max_iterations": args.max_iterations, "optimizer": args.optimizer}
        overrides["polish"] = args.polish
        overrides = {key: value for key, value in overrides.items() if value is not None}
        if args.auto_bones:
            overrides["active_bones"] = "auto"
        config = experiment.load_config(args.config, task=args.task, skeleton=args.skeleton, **overrides)
        source = args.config or "default config"
        chosen |= {"out": args.out, "force": args.force}

    def on_iteration(row) -> None:
        if row.iteration == 1:  # the table (of a staged task: each stage's) starts after its opening lines
            print(TABLE_HEADER, flush=True)
        print_row(row, sys.stdout)

    try:
        done = experiment.run(
            config,
            source=source,
            on_iteration=on_iteration,
            on_message=lambda text: print(f"skelevo: {text}", flush=True),
            on_warning=lambda text: print(f"skelevo: {text}", file=sys.stderr, flush=True),
            progress=sys.stderr,
            **chosen,
        )
    except experiment.RunInterrupted as stop:
        hint = resume_hint(stop.directory)
        print(f"skelevo: interrupted; iteration {stop.iteration} is saved; resume with: {hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if done.success:
        return EXIT_OK
    from skelevo import rundir

    limit = rundir.iteration_limit(rundir.stored_config(done.directory))
    print(f"skelevo: to go on with more iterations: {resume_hint(done.directory)} --max-iterations {limit + 20}")
    return EXIT_NOT_ALL_STANDING
