"""Command line: ``skelevo run``, ``config``, ``evaluate``, ``replay``, ``skeleton``, ``task``.

Exit status: 0 when every skeleton stands, 1 when a run stopped at the iteration limit
without that (result.json is still written), 2 for bad input (one line, no traceback),
130 when interrupted.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from skelevo import __version__
from skelevo.config import Config, default_config_text, load_config, with_overrides
from skelevo.errors import ConfigError
from skelevo.skeleton import skeleton_text

EXIT_OK, EXIT_NOT_ALL_STANDING, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line and exit 2, as for every bad input
        raise ConfigError(message)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, found {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, found {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="skelevo", description="Skeletons that learn to stand up by evolving impulsive forces.")
    parser.add_argument("--version", action="version", version=f"skelevo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run the paper's experiment (or a config's)")
    run.add_argument("--config", help="TOML file; keys it does not set keep their defaults")
    run.add_argument("--seed", type=_positive_int)
    run.add_argument("--out", help="run directory (default: runs/<date>-<time>-seed<N>)")
    run.add_argument("--threads", type=_positive_int, help="native threads (0: one per core)")
    run.add_argument("--max-iterations", type=_positive_int)
    run.add_argument("--force", action="store_true", help="write into a non-empty --out directory")
    run.add_argument("--skeleton", help="a shipped skeleton name or a .skeleton.toml file")
    run.add_argument("--auto-bones", action="store_true", help="choose the active bones by a sensitivity screen")
    run.add_argument("--task", help="a shipped task name or a .task.toml file (see `skelevo task --list`)")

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
    ev.add_argument("--random", type=_positive_int, required=True, metavar="N")
    ev.add_argument("--seed", type=_positive_int, default=0)
    ev.add_argument("--out", required=True, help="JSON file to write")
    ev.add_argument("--config")
    ev.add_argument("--threads", type=_positive_int)
    ev.add_argument("--skeleton", help="a shipped skeleton name or a .skeleton.toml file")
    ev.add_argument("--task", help="a shipped task name or a .task.toml file (see `skelevo task --list`)")

    rp = sub.add_parser("replay", help="re-simulate one skeleton of a run and save its motion")
    rp.add_argument("run_dir")
    rp.add_argument("--skeleton", type=_positive_int, help="1-based index (default: the best)")
    rp.add_argument("--iteration", type=_positive_int, help="1-based (default: the last)")
    rp.add_argument("--fps", type=float, default=60.0)
    rp.add_argument("--out", required=True, help=".npz file: qpos per frame, fps, rise_start")
    return parser


def _config(args: argparse.Namespace) -> Config:
    overrides: dict = {key: getattr(args, key) for key in ("seed", "threads") if getattr(args, key, None) is not None}
    if getattr(args, "max_iterations", None) is not None:
        overrides["evolution"] = {"max_iterations": args.max_iterations}
    if getattr(args, "auto_bones", False):
        overrides["forces"] = {"active_bones": "auto"}
    config = load_config(args.config, task=getattr(args, "task", None), skeleton=getattr(args, "skeleton", None))
    config = with_overrides(config, overrides, "command line")
    if config.forces.active_bones == "auto":
        from skelevo.bone_screen import with_screened_bones

        config, _, spent = with_screened_bones(config, np.random.default_rng([config.seed, 1]))
        print(f"skelevo: bone screen: {spent} evaluations chose active bones {config.forces.active_bones}", flush=True)
    return config


def _evaluator(args: argparse.Namespace, config: Config):
    """Returns the evaluator, naming the config file in errors found while building it
    (unknown bones or joints, poses outside joint ranges)."""
    from skelevo.evaluator import Evaluator

    try:
        return Evaluator(config)
    except ConfigError as exc:
        raise ConfigError(f"{args.config or 'default config'}: {exc}") from None


def _run_dir(args: argparse.Namespace, config: Config) -> Path:
    if args.out:
        out = Path(args.out)
    else:
        out = Path("runs") / f"{datetime.now():%Y%m%d-%H%M%S}-seed{config.seed}"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not args.force:
        raise ConfigError(f"--out {out}: directory is not empty (use --force to write into it)")
    return out


def _machine() -> dict:
    import mujoco

    return {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "skelevo": __version__,
        "platform": platform.platform(),
    }


def _make_dir(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write there ({exc.strerror})") from None


def cmd_run(args: argparse.Namespace) -> int:
    from skelevo.evolution import evolve
    from skelevo.results import (
        TABLE_HEADER,
        print_row,
        result_record,
        write_atomic,
        write_json,
        write_npy,
    )

    config = _config(args)
    out = _run_dir(args, config)
    started = time.perf_counter()
    with _evaluator(args, config) as evaluator:  # bad bones or poses fail here, before any file
        _make_dir(out)
        scene = evaluator.scene
        write_atomic(out / "config.toml", config.to_toml().encode())
        write_atomic(out / "skeleton.toml", skeleton_text(config.skeleton).encode())
        write_npy(out / "seated_state.npy", scene.seated_state)
        print(
            f"skelevo: {config.evolution.population} skeletons, seed {config.seed}, "
            f"active bones {list(scene.plan.bones)}, run directory {out}",
            flush=True,
        )
        print(TABLE_HEADER, flush=True)
        result = evolve(
            evaluator,
            scene.plan,
            config.evolution,
            np.random.default_rng(config.seed),
            on_iteration=lambda row: print_row(row, sys.stdout),
        )
        steps = evaluator.simulator.steps_simulated
    wall = time.perf_counter() - started
    record = result_record(
        config,
        scene.plan,
        result,
        {
            "timings": {"wall_s": wall, "simulated_steps": steps},
            "machine": _machine(),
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
    standing = int(result.history[-1].standing.sum())
    verdict = "every skeleton stands" if result.success else f"{standing} of {config.evolution.population} stand"
    print(
        f"skelevo: {verdict} after {result.iterations} iterations, {result.evaluations} evaluations, "
        f"{wall:.1f} s; wrote {out / 'result.json'}",
        flush=True,
    )
    return EXIT_OK if result.success else EXIT_NOT_ALL_STANDING


def cmd_evaluate(args: argparse.Namespace) -> int:
    from skelevo.evolution import PER_SKELETON
    from skelevo.results import check_writable_file, skeleton_record, wilson_interval, write_json

    config = _config(args)
    out = Path(args.out)
    check_writable_file(out)
    with _evaluator(args, config) as evaluator:
        plan = evaluator.plan
        rng = np.random.default_rng(args.seed)
        genomes = np.vstack([np.zeros((1, plan.size)), plan.sample(rng, args.random)])
        samples = []
        for start in range(0, len(genomes), 100):
            batch = genomes[start : start + 100]
            fit = evaluator(batch)
            metrics = {k: getattr(fit, k) for k in PER_SKELETON}
            reasons = [fit.reason(j) for j in range(len(batch))]
            for j in range(len(batch)):
                kind = "zero" if start + j == 0 else "random"
                samples.append({"kind": kind, **skeleton_record(metrics, reasons, batch, j)})
    random_standing = sum(bool(s["standing"]) for s in samples[1:])
    lo, hi = wilson_interval(random_standing, args.random)
    summary = {
        "zero_stands": bool(samples[0]["standing"]),
        "zero_outcome": samples[0]["outcome"],
        "random_samples": args.random,
        "random_standing": random_standing,
        "random_standing_rate": random_standing / args.random if args.random else 0.0,
        "random_standing_rate_95ci": [lo, hi],
        "seed": args.seed,
    }
    report = {"summary": summary, "active_bones": list(plan.bones), "samples": samples, "config": config.model_dump()}
    write_json(out, report)
    zero = "stands" if summary["zero_stands"] else "does not stand"
    print(
        f"skelevo: zero vector {zero} ({summary['zero_outcome']}); "
        f"{random_standing} of {args.random} random vectors stand "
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


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
        if args.command == "config":
            sys.stdout.write(default_config_text())
            return EXIT_OK
        commands = {
            "run": cmd_run,
            "evaluate": cmd_evaluate,
            "replay": cmd_replay,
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
