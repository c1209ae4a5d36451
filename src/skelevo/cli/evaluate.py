"""``skelevo evaluate``: the zero force vector and N random ones, how many stand."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from skelevo.cli import options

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
    ev.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import experiment
    from skelevo.bench import difficulty_samples
    from skelevo.results import check_writable_file, write_json

    overrides = {} if args.threads is None else {"threads": args.threads}
    config = experiment.load_config(args.config, task=args.task, skeleton=args.skeleton, **overrides)
    config, _ = experiment.screen_bones(config, lambda text: print(f"skelevo: {text}", flush=True))
    out = Path(args.out)
    check_writable_file(out)
    with experiment.open_evaluator(config, args.config or "default config") as evaluator:
        report = difficulty_samples(evaluator, args.random, np.random.default_rng(args.seed))
    summary = report["summary"] | {"seed": args.seed}
    write_json(out, {**report, "summary": summary, "config": config.model_dump()})
    lo, hi = summary["random_standing_rate_95ci"]
    zero = "stands" if summary["zero_stands"] else "does not stand"
    print(
        f"skelevo: zero vector {zero} ({summary['zero_outcome']}); "
        f"{summary['random_standing']} of {args.random} random vectors stand "
        f"({100 * summary['random_standing_rate']:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %); wrote {out}"
    )
    return EXIT_OK
