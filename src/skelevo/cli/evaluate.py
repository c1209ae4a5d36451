"""``skelevo evaluate``: the zero force vector and N random ones, how many stand."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from skelevo.cli import options
from skelevo.errors import ConfigError

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    ev = sub.add_parser(
        "evaluate",
        help="evaluate random force vectors (and the zero vector)",
        parents=[parents["experiment"], parents["threads"]],
    )
    ev.add_argument("--random", type=options.count, required=True, metavar="N")
    ev.add_argument("--seed", type=options.non_negative_int, default=0)
    ev.add_argument("--out", required=True, help="JSON file to write")
    ev.add_argument("--stage", help="of a staged task: the stage's name or 1-based number (default: the first)")
    ev.add_argument(
        "--from", dest="from_dir", metavar="RUN_DIR", help="with --stage K > 1: start from this run's stage K start"
    )
    ev.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import experiment
    from skelevo.bench import difficulty_samples
    from skelevo.results import check_writable_file, write_json
    from skelevo.stages import stage_index

    overrides = {} if args.threads is None else {"threads": args.threads}
    config = experiment.load_config(args.config, task=args.task, skeleton=args.skeleton, **overrides)
    if not config.stages:  # a staged task refuses "auto" bones with the stage it is in
        config, _ = experiment.screen_bones(config, lambda text: print(f"skelevo: {text}", flush=True))
    out = Path(args.out)
    check_writable_file(out)
    with _evaluator(args, config) as evaluator:
        report = difficulty_samples(evaluator, args.random, np.random.default_rng(args.seed))
    stage = config.stages[stage_index(config, args.stage or "1")].name if config.stages else None
    summary = report["summary"] | {"seed": args.seed} | ({"stage": stage} if stage else {})
    write_json(out, {**report, "summary": summary, "config": config.model_dump()})
    lo, hi = summary["random_standing_rate_95ci"]
    reach, reaches = (f"reach the goal of stage {stage}",) * 2 if stage else ("stand", "stands")
    zero = reaches if summary["zero_stands"] else f"does not {reach}"
    print(
        f"skelevo: zero vector {zero} ({summary['zero_outcome']}); "
        f"{summary['random_standing']} of {args.random} random vectors {reach} "
        f"({100 * summary['random_standing_rate']:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %); wrote {out}"
    )
    return EXIT_OK


def _evaluator(args: argparse.Namespace, config):
    """Returns the evaluator to sample: of a staged task, one stage's from its start
    (``skelevo.stages.stage_evaluator``), else the config's."""
    from skelevo import experiment
    from skelevo.stages import stage_evaluator, stage_index

    if config.stages:
        if args.from_dir is not None and not Path(args.from_dir, "config.toml").is_file():
            raise ConfigError(f"--from {args.from_dir}: not a run directory (no config.toml)")
        k = stage_index(config, args.stage or "1")
        return stage_evaluator(config, k, Path(args.from_dir) if args.from_dir else None)
    if args.stage is not None or args.from_dir is not None:
        raise ConfigError(f"--stage: task {config.task!r} has no stages")
    return experiment.open_evaluator(config, args.config or "default config")
