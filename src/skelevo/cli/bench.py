"""``skelevo bench SUITE``: reproduce the paper, difficulty, throughput, scaling, run."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from datetime import datetime
from pathlib import Path

from skelevo.cli import options
from skelevo.errors import ConfigError

SUITES = ("reproduce", "difficulty", "throughput", "scaling", "run", "realism", "bodies")  # see skelevo.bench
EXIT_OK = 0


def _seed_range(text: str) -> range:
    first, sep, last = text.partition(":")
    try:
        seeds = range(int(first), int(last))
    except ValueError:
        seeds = range(0)
    if not sep or not seeds or seeds.start < 0:
        raise argparse.ArgumentTypeError(f"expected A:B with 0 <= A < B (seeds A..B-1), found {text!r}")
    return seeds


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    bench = sub.add_parser(
        "bench",
        help="benchmarks: reproduce the paper, difficulty, throughput, scaling, run, realism, bodies",
        parents=[parents["experiment"], parents["optimizer"], parents["threads_default_cores"], parents["ray"]],
    )
    bench.add_argument("suite", choices=SUITES, metavar="SUITE", help=", ".join(SUITES))
    bench.add_argument(
        "--runs", type=options.count, help="reproduce, realism, bodies: independent runs (default 100, 20, 10)"
    )
    bench.add_argument("--seeds", type=_seed_range, help="reproduce, realism, bodies: seeds A:B (A, A+1, ..., B-1)")
    bench.add_argument("--samples", type=options.count, default=1000, help="difficulty: random vectors (default 1000)")
    bench.add_argument("--seed", type=options.non_negative_int, default=0, help="difficulty, throughput: seed")
    bench.add_argument("--population", type=options.count, default=20, help="throughput: genomes per evaluation")
    bench.add_argument("--repetitions", type=options.count, default=5, help="throughput, run: timed repetitions")
    bench.add_argument("--out", help="JSON file (default runs/bench/SUITE-<date>-<time>.json); a .md table beside it")
    bench.add_argument("--backend", choices=("threads", "ray"), default="threads", help="reproduce: where runs go")
    bench.add_argument("--no-render", action="store_true", help="run: time the run without its video and film strip")
    bench.add_argument("--no-export", action="store_true", help="run: time the run without best.bvh and best.glb")
    bench.set_defaults(handler=execute)


def _progress(run: dict) -> None:
    verdict = "success" if run["success"] else "FAILED"
    print(
        f"seed {run['seed']:>4}: {verdict} in {run['iterations']:>2} iterations, "
        f"{run['evaluations']:>4} evaluations, {run['wall_s']:.1f} s",
        file=sys.stderr,
        flush=True,
    )


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo import bench, experiment
    from skelevo.results import check_writable_file, write_atomic, write_json

    overrides = {} if args.optimizer is None else {"optimizer": args.optimizer}
    config = experiment.load_config(args.config, task=args.task, skeleton=args.skeleton, **overrides)
    config, _ = experiment.screen_bones(config, lambda text: print(f"skelevo: {text}", flush=True))
    threads = args.threads if args.threads else (os.cpu_count() or 1)
    out = Path(args.out) if args.out else Path("runs") / "bench" / f"{args.suite}-{datetime.now():%Y%m%d-%H%M%S}.json"
    if out.suffix == ".md":  # the table's name given: the record goes beside it, not over it
        out = out.with_suffix(".json")
    markdown_path = out.with_suffix(".md")
    if args.runs is not None and args.seeds is not None and args.runs != len(args.seeds):
        raise ConfigError(f"--runs {args.runs} and --seeds {args.seeds.start}:{args.seeds.stop} disagree; give one")
    if args.backend == "ray" and args.suite != "reproduce":
        raise ConfigError(f"--backend ray: only the reproduce suite spreads over a cluster, not {args.suite}")
    if args.backend != "ray" and (args.address or args.workers):
        raise ConfigError("--address and --workers need --backend ray")
    experiment.open_evaluator(config, args.config or "default config").close()  # bad bones or poses: one line
    if args.out is None:
        out.parent.mkdir(parents=True, exist_ok=True)
    check_writable_file(out)
    check_writable_file(markdown_path)
    started = datetime.now().astimezone()
    t0 = time.perf_counter()
    if args.suite == "reproduce":
        seeds = list(args.seeds if args.seeds is not None else range(args.runs if args.runs is not None else 100))
        map_runs = None
        if args.backend == "ray":  # one run per Ray task and CPU, each on one native thread
            from skelevo.backends.ray import map_runs as ray_map_runs

            threads = 1

            def map_runs(function, items):
                return ray_map_runs(function, items, address=args.address, workers=args.workers)

        results = bench.reproduce(config, seeds, threads, _progress, map_runs=map_runs)
        table = bench.reproduce_markdown(results)
    elif args.suite == "realism":
        seeds = list(args.seeds if args.seeds is not None else range(args.runs if args.runs is not None else 20))
        results = bench.realism(config, seeds, threads, _progress)
        table = bench.realism_markdown(results)
    elif args.suite == "bodies":  # the task on every body of the sweep (bench.SWEEP_*), --skeleton ignored
        import tempfile

        seeds = list(args.seeds if args.seeds is not None else range(args.runs if args.runs is not None else 10))
        rows = []
        with tempfile.TemporaryDirectory() as directory:
            for skeleton in bench.sweep_skeletons(Path(directory)):
                print(f"skelevo: {Path(skeleton).name}", file=sys.stderr, flush=True)
                body = experiment.load_config(args.config, task=args.task, skeleton=skeleton, **overrides)
                rows.append(bench.body_row(skeleton, bench.reproduce(body, seeds, threads, _progress)))
        results = {"task": config.task, "bodies": rows}
        table = bench.bodies_markdown(config.task, rows)
    elif args.suite == "difficulty":
        results = bench.difficulty(config, args.samples, args.seed, threads)
        table = bench.difficulty_markdown(results)
    elif args.suite in ("throughput", "scaling"):
        counts = [threads] if args.suite == "throughput" else list(range(1, max(2, os.cpu_count() or 1) + 1))
        if args.suite == "throughput" and threads != 1:
            counts = [1, threads]
        rows = [bench.throughput(config, n, args.population, args.repetitions, args.seed) for n in counts]
        results = {"by_threads": rows}
        table = bench.throughput_markdown(rows)
    else:
        flags = {"--config": args.config, "--skeleton": args.skeleton, "--task": args.task,
                 "--optimizer": args.optimizer, "--threads": args.threads}  # fmt: skip
        extra = [text for key, value in flags.items() if value for text in (key, str(value))]
        extra += [flag for flag, off in (("--no-render", args.no_render), ("--no-export", args.no_export)) if off]
        results = bench.run_command(args.repetitions, extra)
        table = bench.run_markdown(results)
    record = {
        "suite": args.suite,
        "command": "skelevo " + shlex.join(argv),
        "started": started.isoformat(timespec="seconds"),
        "bench_wall_s": time.perf_counter() - t0,
        "commit": bench.commit(),
        "machine": bench.machine(),
        "threads": threads,
        "results": results,
        "markdown": table,
    }
    write_json(out, record)
    write_atomic(markdown_path, table.encode())
    sys.stdout.write(table)
    print(f"skelevo: wrote {out} and {markdown_path}", file=sys.stderr)
    return EXIT_OK
