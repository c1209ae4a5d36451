"""Command line: ``skelevo run``, ``config``, ``evaluate``, ``replay``, ``export``,
``render``, ``view``, ``bench``, ``skeleton``, ``task``.

Exit status: 0 when every skeleton stands, 1 when a run stopped at the iteration limit
without that (result.json is still written), 2 for bad input (one line, no traceback),
130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import get_args

import numpy as np

from skelevo import __version__
from skelevo.config import Config, OptimizerName, default_config_text, load_config, with_overrides
from skelevo.errors import ConfigError

BENCH_SUITES = ("reproduce", "difficulty", "throughput", "scaling", "run")  # see skelevo.bench
MAX_THREADS = 1024  # as the config's threads
BONE_SCREEN = "bone_screen.json"  # what --auto-bones' screen chose and spent, in the run directory
EXIT_OK, EXIT_NOT_ALL_STANDING, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line and exit 2, as for every bad input
        raise ConfigError(message)


def _whole_number(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, found {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected a number >= {minimum}, found {value}")
    return value


def _non_negative_int(text: str) -> int:
    return _whole_number(text, 0)


def _count(text: str) -> int:
    return _whole_number(text, 1)


def _threads(text: str) -> int:
    value = _whole_number(text, 0)
    if value > MAX_THREADS:
        raise argparse.ArgumentTypeError(f"expected at most {MAX_THREADS} threads, found {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="skelevo", description="Skeletons that learn to stand up by evolving impulsive forces.")
    parser.add_argument("--version", action="version", version=f"skelevo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run the paper's experiment (or a config's)")
    run.add_argument("--config", help="TOML file; keys it does not set keep their defaults")
    run.add_argument("--seed", type=_non_negative_int)
    run.add_argument("--out", help="run directory (default: runs/<date>-<time>-seed<N>)")
    run.add_argument("--threads", type=_threads, help="native threads (0: one per core)")
    run.add_argument("--max-iterations", type=_non_negative_int)
    run.add_argument("--optimizer", choices=get_args(OptimizerName), help="default: the config's (paper)")
    run.add_argument("--force", action="store_true", help="start afresh in a non-empty --out directory")
    run.add_argument("--resume", metavar="DIR", help="continue the interrupted run in DIR (with its config)")
    run.add_argument("--no-render", action="store_true", help="skip the video and film strip (plots and report stay)")
    run.add_argument("--no-export", action="store_true", help="skip best.bvh and best.glb")
    run.add_argument("--backend", default="threads", help="threads (this process, default) or ray")
    run.add_argument("--address", help="ray: auto or HOST:PORT of a running cluster (default: a private local one)")
    run.add_argument("--workers", type=_count, help="ray: workers, one CPU each (default: every CPU)")
    run.add_argument("--batch-size", type=_count, help="ray: genomes per call to a worker")
    run.add_argument("--skeleton", help="a shipped skeleton name or a .skeleton.toml file")
    run.add_argument("--task", help="a shipped task name or a .task.toml file (see `skelevo task --list`)")
    run.add_argument("--auto-bones", action="store_true", help="choose the active bones by a sensitivity screen")

    sub.add_parser("config", help="print the default config as TOML")

    tk = sub.add_parser("task", help="list the shipped tasks")
    tk.add_argument("--list", action="store_true", required=True, help="list the shipped tasks")

    sk = sub.add_parser("skeleton", help="write a skeleton file for a body (de Leva), or list the shipped ones")
    sk.add_argument("--list", action="store_true", help="list the shipped skeletons")
    sk.add_argument("--stature", type=float, help="m")
    sk.add_argument("--mass", type=float, help="kg")
    sk.add_argument("--sex", choices=["male", "female"])
    sk.add_argument("--neck", action="store_true", help="split the head into a Neck and a Head bone")
    sk.add_argument("--name", help="the skeleton's name (default: from sex, stature and mass)")
    sk.add_argument("--out", help=".skeleton.toml file to write")

    ev = sub.add_parser("evaluate", help="evaluate random force vectors (and the zero vector)")
    ev.add_argument("--random", type=_count, required=True, metavar="N")
    ev.add_argument("--seed", type=_non_negative_int, default=0)
    ev.add_argument("--out", required=True, help="JSON file to write")
    ev.add_argument("--config")
    ev.add_argument("--threads", type=_threads)
    ev.add_argument("--skeleton", help="a shipped skeleton name or a .skeleton.toml file")
    ev.add_argument("--task", help="a shipped task name or a .task.toml file (see `skelevo task --list`)")
    ev.add_argument("--stage", help="of a staged task: the stage's name or 1-based number (default: the first)")
    ev.add_argument(
        "--from", dest="from_dir", metavar="RUN_DIR", help="with --stage K > 1: start from this run's stage K start"
    )

    rp = sub.add_parser("replay", help="re-simulate one skeleton of a run and save its motion")
    rp.add_argument("run_dir")
    rp.add_argument("--skeleton", type=_non_negative_int, help="1-based index (default: the best)")
    rp.add_argument("--iteration", type=_non_negative_int, help="1-based (default: the last)")
    rp.add_argument("--fps", type=float, default=60.0)
    rp.add_argument("--out", required=True, help=".npz file: qpos per frame, fps, rise_start")

    ex = sub.add_parser("export", help="write a skeleton's whole motion as best.bvh and best.glb in the run directory")
    ex.add_argument("run_dir")
    ex.add_argument("--skeleton", type=_non_negative_int, help="1-based index (default: the best)")
    ex.add_argument("--iteration", type=_non_negative_int, help="1-based (default: the last)")
    ex.add_argument("--fps", type=int, choices=(30, 60), default=30)
    ex.add_argument(
        "--population", action="store_true", help="instead: every skeleton of the iteration, side by side, as one .glb"
    )
    rd = sub.add_parser("render", help="write run.mp4, filmstrip.png, fitness.png and report.html of a run")
    rd.add_argument("run_dir")
    rd.add_argument("--width", type=_count, default=960, help="video width, px (default 960; height follows)")
    rd.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20), motion in real time")
    rd.add_argument("--threads", type=_threads, help="native threads for the re-simulation")

    vw = sub.add_parser("view", help="replay one skeleton of a run in MuJoCo's interactive viewer")
    vw.add_argument("run_dir")
    vw.add_argument("--skeleton", type=_non_negative_int, help="1-based index (default: the best)")
    vw.add_argument("--iteration", type=_non_negative_int, help="1-based (default: the last)")

    bench = sub.add_parser("bench", help="benchmarks: reproduce the paper, difficulty, throughput, scaling, run")
    bench.add_argument("suite", choices=BENCH_SUITES, metavar="SUITE", help=", ".join(BENCH_SUITES))
    bench.add_argument("--runs", type=_count, help="reproduce: independent runs (default 100: seeds 0..99)")
    bench.add_argument("--seeds", type=_seed_range, help="reproduce: seeds A:B (A, A+1, ..., B-1)")
    bench.add_argument("--samples", type=_count, default=1000, help="difficulty: random vectors (default 1000)")
    bench.add_argument("--seed", type=_non_negative_int, default=0, help="difficulty, throughput: seed of the vectors")
    bench.add_argument("--threads", type=_threads, help="native threads (default: one per core)")
    bench.add_argument("--population", type=_count, default=20, help="throughput: genomes per evaluation")
    bench.add_argument("--repetitions", type=_count, default=5, help="throughput, run: timed repetitions")
    bench.add_argument("--config", help="TOML file of the experiment (default: the paper's)")
    bench.add_argument("--skeleton", help="a shipped skeleton name or a .skeleton.toml file")
    bench.add_argument("--task", help="a shipped task name or a .task.toml file")
    bench.add_argument("--optimizer", choices=get_args(OptimizerName), help="default: the config's (paper)")
    bench.add_argument("--out", help="JSON file (default runs/bench/SUITE-<date>-<time>.json); a .md table beside it")
    bench.add_argument("--backend", choices=("threads", "ray"), default="threads", help="reproduce: where runs go")
    bench.add_argument("--address", help="ray: auto or HOST:PORT of a running cluster (default: a private local one)")
    bench.add_argument("--workers", type=_count, help="ray: runs at once (default: the cluster's CPUs)")
    return parser


def _seed_range(text: str) -> range:
    first, sep, last = text.partition(":")
    try:
        seeds = range(int(first), int(last))
    except ValueError:
        seeds = range(0)
    if not sep or not seeds or seeds.start < 0:
        raise argparse.ArgumentTypeError(f"expected A:B with 0 <= A < B (seeds A..B-1), found {text!r}")
    return seeds


def _config(args: argparse.Namespace) -> Config:
    overrides: dict = {key: getattr(args, key) for key in ("seed", "threads") if getattr(args, key, None) is not None}
    evolution = {k: getattr(args, k, None) for k in ("max_iterations", "optimizer")}
    if any(v is not None for v in evolution.values()):
        overrides["evolution"] = {k: v for k, v in evolution.items() if v is not None}
    if getattr(args, "auto_bones", False):
        overrides["forces"] = {"active_bones": "auto"}
    config = load_config(args.config, task=getattr(args, "task", None), skeleton=getattr(args, "skeleton", None))
    config = with_overrides(config, overrides, "command line")
    if config.forces.active_bones == "auto":
        from skelevo.bone_screen import with_screened_bones

        config, correlation, spent = with_screened_bones(config, np.random.default_rng([config.seed, 1]))
        print(f"skelevo: bone screen: {spent} evaluations chose active bones {config.forces.active_bones}", flush=True)
        args.bone_screen = {  # recorded by `run` (bone_screen.json, result.json): part of the run's cost
            "evaluations": spent,
            "active_bones": list(config.forces.active_bones),
            "correlation_with_minus_psi": correlation.tolist(),  # per bone 1..n, Spearman
        }
    return config


def _evaluator(args: argparse.Namespace, config: Config):
    """Returns the evaluator, naming the config file in errors found while building it
    (unknown bones or joints, poses outside joint ranges)."""
    from skelevo.backends import BackendError, open_evaluator

    options = {key: getattr(args, key, None) for key in ("address", "workers", "batch_size")}
    try:
        return open_evaluator(config, getattr(args, "backend", "threads"), **options)
    except BackendError:
        raise
    except ConfigError as exc:
        raise ConfigError(f"{args.config or 'default config'}: {exc}") from None


def _run_setup(args: argparse.Namespace) -> tuple[Config, Path, bool]:
    """Returns the config, the run directory and whether the run there is resumed."""
    from skelevo import rundir

    if args.resume:
        keys = ("config", "seed", "max_iterations", "optimizer", "out", "skeleton", "task")
        given = [f"--{k.replace('_', '-')}" for k in keys if getattr(args, k) is not None]
        given += [flag for flag, on in (("--auto-bones", args.auto_bones), ("--force", args.force)) if on]
        if given:
            raise ConfigError(f"--resume: the run keeps its own config; drop {', '.join(given)}")
        out = Path(args.resume)
        return rundir.stored_config(out, args.threads), out, True
    config = _config(args)
    out = Path(args.out) if args.out else Path("runs") / f"{datetime.now():%Y%m%d-%H%M%S}-seed{config.seed}"
    return config, out, rundir.choose(out, config, args.force)


def _make_dir(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write there ({exc.strerror})") from None


def cmd_run(args: argparse.Namespace) -> int:
    from skelevo import rundir
    from skelevo.checkpoint import CHECKPOINT, load_checkpoint, save_checkpoint, saved_iteration
    from skelevo.evolution import evolve, replay
    from skelevo.optimizers import make_optimizer
    from skelevo.results import TABLE_HEADER, machine_info, print_row, result_record, write_json

    config, out, resuming = _run_setup(args)
    if config.stages:  # a staged task: skelevo.stages runs its stages in order
        from skelevo.stages import check_stages, run_stages, staged_record

        if args.backend != "threads":
            raise ConfigError(f"--backend {args.backend}: a staged task runs on the threads backend")
        check_stages(config)  # bad key poses fail here, before any file
        _make_dir(out)
        with rundir.interrupts_as_keyboard_interrupt():
            print(f"skelevo: {config.evolution.population} skeletons, seed {config.seed}, "
                  f"{len(config.stages)} stages, run directory {out}", flush=True)  # fmt: skip
            try:
                runs = run_stages(config, out, resuming)
            except KeyboardInterrupt:
                print(f"skelevo: interrupted; resume with: {rundir.resume_hint(out)}", file=sys.stderr)
                return EXIT_INTERRUPTED
        record = staged_record(config, runs, {"optimizer": config.evolution.optimizer})
        write_json(out / "result.json", record)
        done = ", ".join(f"{r.name} {'ok' if r.result.success else 'FAILED'} in {r.result.iterations}" for r in runs)
        verdict = "every stage succeeded" if record["success"] else f"stage {record['failed_stage']} failed"
        print(f"skelevo: {verdict} ({done}; {record['evaluations']} evaluations, "
              f"{record['timings']['wall_s']:.1f} s); wrote {out / 'result.json'}", flush=True)  # fmt: skip
        _after_run(args, out, config)
        return EXIT_OK if record["success"] else EXIT_NOT_ALL_STANDING
    started = time.perf_counter()
    with rundir.interrupts_as_keyboard_interrupt(), _evaluator(args, config) as evaluator:
        scene = evaluator.scene  # bad bones or poses fail above, before any file
        backend = evaluator.describe()
        optimizer = make_optimizer(scene.plan, config.evolution, np.random.default_rng(config.seed))
        checkpoint = load_checkpoint(out, config, optimizer.name, scene.plan.size) if resuming else None
        _make_dir(out)
        rundir.start(out, config, scene.seated_state, resuming)
        screen = getattr(args, "bone_screen", None)
        if screen:
            write_json(out / BONE_SCREEN, screen)
        elif (out / BONE_SCREEN).is_file():  # a resumed run whose bones were screened when it started
            screen = json.loads((out / BONE_SCREEN).read_text())
        earlier = checkpoint.timings if checkpoint else {"wall_s": 0.0, "simulated_steps": 0, "resumes": -1}

        def timings() -> dict:
            return {
                "wall_s": earlier["wall_s"] + time.perf_counter() - started,
                "simulated_steps": earlier["simulated_steps"] + evaluator.steps_simulated,
                "resumes": earlier["resumes"] + 1,
            }

        def on_iteration(row, so_far) -> None:
            save_checkpoint(out, config, optimizer, so_far, timings())
            print_row(row, sys.stdout)

        print(
            f"skelevo: {config.evolution.population} skeletons, seed {config.seed}, "
            f"active bones {list(scene.plan.bones)}, run directory {out}",
            flush=True,
        )
        try:
            so_far = replay(optimizer, checkpoint.steps if checkpoint else ())
            if checkpoint:
                checkpoint.check_replay(optimizer, so_far)
                print(f"skelevo: resuming after iteration {so_far.iterations} ({out / CHECKPOINT})", flush=True)
            print(TABLE_HEADER, flush=True)
            for row in so_far.history:
                print_row(row, sys.stdout)
            result = evolve(evaluator, optimizer, on_iteration=on_iteration, resume=so_far)
        except KeyboardInterrupt:
            saved, hint = saved_iteration(out), rundir.resume_hint(out)
            print(f"skelevo: interrupted; iteration {saved} is saved; resume with: {hint}", file=sys.stderr)
            return EXIT_INTERRUPTED
    record = result_record(
        config,
        scene.plan,
        result,
        {
            "optimizer": optimizer.name,
            **({"bone_screen": screen} if screen else {}),
            "timings": timings(),
            "machine": {**machine_info(), **backend},
            "replay": {
                "config": "config.toml",
                "skeleton": "skeleton.toml",
                "seated_state": "seated_state.npy",
                "note": "any skeleton's motion is the simulation of its forces_Ns from seated_state with "
                "config.toml and skeleton.toml: `skelevo replay RUN_DIR --out motion.npz`",
            },
        },
    )
    write_json(out / "result.json", record)
    wall = record["timings"]["wall_s"]
    standing = int(result.history[-1].standing.sum())
    verdict = "every skeleton stands" if result.success else f"{standing} of {config.evolution.population} stand"
    diverged = f", {result.diverged} diverged" if result.diverged else ""
    print(
        f"skelevo: {verdict} after {result.iterations} iterations, {result.evaluations} evaluations{diverged}, "
        f"{wall:.1f} s; wrote {out / 'result.json'}",
        flush=True,
    )
    _after_run(args, out, config)
    return EXIT_OK if result.success else EXIT_NOT_ALL_STANDING


def _after_run(args: argparse.Namespace, out: Path, config: Config) -> None:
    """Writes the exports, the video and film strip, and the report of a finished run."""
    if not args.no_export:
        _export_after_run(out)
    if not args.no_render:
        from skelevo.render import FPS, WIDTH, NoOpenGL

        try:
            _render(out, width=WIDTH, fps=FPS, threads=config.threads)
        except NoOpenGL as exc:
            print(f"skelevo: no video or film strip: {exc}", file=sys.stderr, flush=True)
        except Exception as exc:  # the run is written: a failed video must not cost it
            print(f"skelevo: warning: the video failed ({exc}); `skelevo render {out}` retries", file=sys.stderr)
    _report(out)


def _render(run_dir: Path, width: int, fps: float, threads: int | None) -> None:
    from skelevo.render import render_run

    rendered = render_run(run_dir, width=width, fps=fps, threads=threads)
    print(
        f"skelevo: wrote {run_dir / 'run.mp4'} ({sum(rendered.frames_per_iteration)} frames, "
        f"{rendered.width}x{rendered.height}, {rendered.fps:g} fps) and {run_dir / 'filmstrip.png'} "
        f"in {rendered.seconds:.1f} s",
        flush=True,
    )


def _report(run_dir: Path) -> None:
    from skelevo.report import write_fitness_plot, write_report

    write_fitness_plot(run_dir)
    print(f"skelevo: wrote {run_dir / 'fitness.png'} and {write_report(run_dir)}", flush=True)


def cmd_render(args: argparse.Namespace) -> int:
    from skelevo.replay import load_result

    if not 1.0 <= args.fps <= 120.0:
        raise ConfigError(f"--fps: expected 1..120, found {args.fps:g}")
    if not 64 <= args.width <= 3840:
        raise ConfigError(f"--width: expected 64..3840 px, found {args.width}")
    run_dir = Path(args.run_dir)
    load_result(run_dir)  # a finished run directory, before any work
    _render(run_dir, width=args.width, fps=args.fps, threads=args.threads)
    _report(run_dir)
    return EXIT_OK


def cmd_view(args: argparse.Namespace) -> int:
    from skelevo.viewer import view

    view(Path(args.run_dir), args.skeleton, args.iteration)
    return EXIT_OK


def cmd_evaluate(args: argparse.Namespace) -> int:
    from skelevo.bench import difficulty_samples
    from skelevo.results import check_writable_file, write_json

    config = _config(args)
    out = Path(args.out)
    check_writable_file(out)
    if config.stages:  # one stage's difficulty, from its start
        from skelevo.stages import stage_evaluator, stage_index

        k = stage_index(config, args.stage or "1")
        if args.from_dir is not None and not Path(args.from_dir, "config.toml").is_file():
            raise ConfigError(f"--from {args.from_dir}: not a run directory (no config.toml)")
        evaluator = stage_evaluator(config, k, Path(args.from_dir) if args.from_dir else None)
    elif args.stage is not None or args.from_dir is not None:
        raise ConfigError(f"--stage: task {config.task!r} has no stages")
    else:
        evaluator = _evaluator(args, config)
    with evaluator:
        report = difficulty_samples(evaluator, args.random, np.random.default_rng(args.seed))
    summary = report["summary"] | {"seed": args.seed} | ({"stage": config.stages[k].name} if config.stages else {})
    write_json(out, {**report, "summary": summary, "config": config.model_dump()})
    lo, hi = summary["random_standing_rate_95ci"]
    reach, reaches = ("reach the goal of stage " + summary["stage"],) * 2 if config.stages else ("stand", "stands")
    zero = reaches if summary["zero_stands"] else f"does not {reach}"
    print(
        f"skelevo: zero vector {zero} ({summary['zero_outcome']}); "
        f"{summary['random_standing']} of {args.random} random vectors {reach} "
        f"({100 * summary['random_standing_rate']:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %); wrote {out}"
    )
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    import io

    from skelevo.replay import frames_at, replay
    from skelevo.results import check_writable_file, write_atomic

    if not 1.0 <= args.fps <= 1000.0:
        raise ConfigError(f"--fps: expected 1..1000, found {args.fps:g}")
    check_writable_file(Path(args.out))
    motion = replay(Path(args.run_dir), args.skeleton, args.iteration)
    frames = frames_at(motion, args.fps)
    buffer = io.BytesIO()
    rise_start_s = motion.rise_start * motion.timestep
    np.savez(buffer, qpos=frames, fps=args.fps, rise_start_s=rise_start_s, forces_Ns=motion.forces)
    write_atomic(Path(args.out), buffer.getvalue())
    print(
        f"skelevo: {len(frames)} frames at {args.fps:g} fps, fitness {motion.fitness:.4f}, "
        f"{'standing' if motion.standing else 'not standing'}; wrote {args.out}"
    )
    return EXIT_OK


def cmd_task(args: argparse.Namespace) -> int:
    from skelevo.tasks import load_task, shipped_tasks

    for name in shipped_tasks():
        print(f"{name}: {load_task(name)[0].get('description', '')}")
    return EXIT_OK


def cmd_skeleton(args: argparse.Namespace) -> int:
    from skelevo.anthropometry import generate, to_toml
    from skelevo.results import check_writable_file, write_atomic
    from skelevo.skeleton import load_skeleton, parse_skeleton, shipped_skeletons

    if args.list:
        for name in shipped_skeletons():
            sk = load_skeleton(name)
            print(f"{name}: {sk.sex}, {sk.stature:g} m, {sk.mass:g} kg, {len(sk.bones)} bones, {len(sk.joints)} joints")
        return EXIT_OK
    missing = [f"--{k}" for k in ("stature", "mass", "sex", "out") if getattr(args, k) is None]
    if missing:
        raise ConfigError(f"skelevo skeleton: needs {', '.join(missing)} (or --list)")
    try:
        document = generate(args.stature, args.mass, args.sex, name=args.name, neck=args.neck)
    except ValueError as exc:
        raise ConfigError(f"skelevo skeleton: {exc}") from None
    out = Path(args.out)
    check_writable_file(out)
    text = to_toml(document)
    sk = parse_skeleton(text, str(out))  # every check of a skeleton file holds before it is written
    write_atomic(out, text.encode())
    print(f"skelevo: wrote {out}: {sk.name}, {sk.mass:g} kg, {len(sk.bones)} bones")
    return EXIT_OK


def _export_after_run(out: Path) -> None:
    """Writes best.bvh and best.glb; a failure costs the run nothing but one line on stderr."""
    from skelevo.export import export_motion

    try:
        export_motion(out)
    except Exception as exc:  # the run's results are written; the export is a convenience
        print(f"skelevo: warning: export of the best motion failed ({type(exc).__name__}: {exc})", file=sys.stderr)


def cmd_export(args: argparse.Namespace) -> int:
    from skelevo.export import export_motion, export_population

    if args.population and args.skeleton is not None:
        raise ConfigError("--population exports every skeleton; leave out --skeleton")
    if args.population:
        done = export_population(Path(args.run_dir), args.iteration, args.fps)
    else:
        done = export_motion(Path(args.run_dir), args.skeleton, args.iteration, args.fps)
    sizes = ", ".join(f"{path} ({size / 1024:.0f} KiB)" for path, size in done.files.items())
    print(
        f"skelevo: {done.frames} frames at {done.fps} fps, {'standing' if done.standing else 'not all standing'} "
        f"at the end, {done.seconds:.1f} s; wrote {sizes}"
    )
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from skelevo import bench
    from skelevo.results import check_writable_file, write_atomic, write_json

    config = _config(
        argparse.Namespace(config=args.config, task=args.task, skeleton=args.skeleton, optimizer=args.optimizer)
    )
    threads = args.threads if args.threads else (os.cpu_count() or 1)
    out = Path(args.out) if args.out else Path("runs") / "bench" / f"{args.suite}-{datetime.now():%Y%m%d-%H%M%S}.json"
    markdown_path = out.with_suffix(".md")
    if args.runs is not None and args.seeds is not None and args.runs != len(args.seeds):
        raise ConfigError(f"--runs {args.runs} and --seeds {args.seeds.start}:{args.seeds.stop} disagree; give one")
    if args.backend == "ray" and args.suite != "reproduce":
        raise ConfigError(f"--backend ray: only the reproduce suite spreads over a cluster, not {args.suite}")
    if args.backend != "ray" and (args.address or args.workers):
        raise ConfigError("--address and --workers need --backend ray")
    _evaluator(argparse.Namespace(config=args.config), config).close()  # bad bones or poses fail here, in one line
    if args.out is None:
        out.parent.mkdir(parents=True, exist_ok=True)
    check_writable_file(out)
    check_writable_file(markdown_path)
    started = datetime.now().astimezone()
    t0 = time.perf_counter()
    if args.suite == "reproduce":
        seeds = list(args.seeds if args.seeds is not None else range(args.runs if args.runs is not None else 100))

        def progress(run: dict) -> None:
            verdict = "success" if run["success"] else "FAILED"
            print(
                f"seed {run['seed']:>4}: {verdict} in {run['iterations']:>2} iterations, "
                f"{run['evaluations']:>4} evaluations, {run['wall_s']:.1f} s",
                file=sys.stderr,
                flush=True,
            )

        map_runs = None
        if args.backend == "ray":  # one run per Ray task and CPU, each on one native thread
            from skelevo.backends.ray import map_runs as ray_map_runs

            threads = 1

            def map_runs(function, items):
                return ray_map_runs(function, items, address=args.address, workers=args.workers)

        results = bench.reproduce(config, seeds, threads, progress, map_runs=map_runs)
        table = bench.reproduce_markdown(results)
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
        options = {"--config": args.config, "--skeleton": args.skeleton, "--task": args.task,
                   "--optimizer": args.optimizer, "--threads": args.threads}  # fmt: skip
        extra = [text for key, value in options.items() if value for text in (key, str(value))]
        results = bench.run_command(args.repetitions, extra)
        table = bench.run_markdown(results)
    record = {
        "suite": args.suite,
        "command": "skelevo " + shlex.join(args.argv),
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
    try:
        args = _parser().parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)
        if args.command == "config":
            sys.stdout.write(default_config_text())
            return EXIT_OK
        commands = {
            "run": cmd_run,
            "evaluate": cmd_evaluate,
            "replay": cmd_replay,
            "export": cmd_export,
            "bench": cmd_bench,
            "render": cmd_render,
            "view": cmd_view,
            "skeleton": cmd_skeleton,
            "task": cmd_task,
        }
        return commands[args.command](args)
    except ConfigError as exc:
        print(f"skelevo: error: {exc}", file=sys.stderr)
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


if __name__ == "__main__":
    sys.exit(main())
