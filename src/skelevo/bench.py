"""Benchmarks: does skelevo reproduce the paper's claims, and how close to the physics
engine's own limit does it run?

Suites (``skelevo bench SUITE``):

- ``reproduce``: independent runs of an experiment (the default: the paper's), success
  rate, iterations and evaluations to success, wall time per run, first-iteration
  success, beside the paper's figures.
- ``difficulty``: the share of the zero and of random force vectors that stand, with a
  95 % Wilson interval.
- ``throughput``: simulated steps per wall second of skelevo's evaluator against raw
  ``mujoco.rollout`` of the same model, initial state, force inputs and step count with
  the same threads, in the same process, alternating, several repetitions.
- ``scaling``: ``throughput`` at 1, 2, ... threads (up to the machine's cores).
- ``run``: the ``skelevo run`` command itself (by default with its video, film strip
  and exports), in fresh processes: wall time, CPU time, load average and peak memory.
- ``realism``: independent runs, and the realism measures (``skelevo.realism``) of each
  run's best motion, beside the human figures they should be compared with.

Every suite returns a JSON-able record (machine, versions, commit, command, parameters,
results) and a Markdown table; nothing here asserts a timing.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

from skelevo.config import Config
from skelevo.evaluator import Evaluator, evaluate
from skelevo.experiment import evolve
from skelevo.optimizers import PER_SKELETON
from skelevo.realism import HUMAN_FIGURES
from skelevo.results import skeleton_record, wilson_interval

# What the paper reports (§V-VI) for its experiment, UE4/PhysX, 10 skeletons.
PAPER = {
    "runs": "more than 100",
    "success_rate": "100 %",
    "max_iterations": "< 40",
    "example_iterations": "14",
    "first_iteration_success": 'about 10 % ("about 90 % of cases" need more iterations)',
    "speed": "real time, rendering included",
}


# --- reproduce ---------------------------------------------------------------------


def reproduce_one(config: Config, seed: int, threads: int) -> dict:
    """Returns the summary of one run of ``config`` with ``seed``: success, iterations,
    evaluations, whether the first iteration had a standing skeleton, wall time (s,
    scene building included), simulated steps. A top-level function, so that a cluster
    backend can ship it to workers. The evolution of ``skelevo.run``, without its run
    directory: no checkpoint, record or exports to write."""
    config = config.model_copy(update={"seed": seed})
    started = time.perf_counter()
    if config.stages:
        return _reproduce_staged(config, threads, started)
    with Evaluator(config, threads=threads) as evaluator:
        result = evolve(evaluator, config)
        steps = evaluator.simulator.steps_simulated
        timestep = evaluator.scene.timestep
    wall = time.perf_counter() - started
    return {
        "seed": seed,
        "success": result.success,
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "first_iteration_standing": int(result.history[0].standing.sum()),
        "standing_at_end": int(result.history[-1].standing.sum()),
        "wall_s": wall,
        "simulated_steps": steps,
        "simulated_skeleton_s_per_wall_s": steps * timestep / wall,
    }


def _reproduce_staged(config: Config, threads: int, started: float) -> dict:
    """reproduce_one of a staged task: totals over the stages, and per stage its success,
    iterations, evaluations and wall time."""
    from skelevo.stages import run_stages

    runs = run_stages(config, None, threads=threads)  # a benchmark prints one line per run, not tables
    wall = time.perf_counter() - started
    steps = sum(r.simulated_steps for r in runs)
    return {
        "seed": config.seed,
        "success": len(runs) == len(config.stages) and runs[-1].result.success,
        "iterations": sum(r.result.iterations for r in runs),
        "evaluations": sum(r.result.evaluations for r in runs),
        "first_iteration_standing": int(runs[0].result.history[0].standing.sum()),
        "standing_at_end": int(runs[-1].result.history[-1].standing.sum()),
        "wall_s": wall,
        "simulated_steps": steps,
        "simulated_skeleton_s_per_wall_s": steps * config.physics.timestep / wall,
        "stages": [
            {
                "name": r.name,
                "success": r.result.success,
                "iterations": r.result.iterations,
                "evaluations": r.result.evaluations,
                "wall_s": r.wall_s,
            }  # fmt: skip
            for r in runs
        ],
    }


def _spread(values: Iterable[float]) -> dict:
    v = np.asarray(list(values), dtype=float)
    if v.size == 0:
        return {"min": None, "median": None, "p90": None, "max": None}
    return {
        "min": float(v.min()),
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
        "max": float(v.max()),
    }


def reproduce(
    config: Config,
    seeds: list[int],
    threads: int,
    progress: Callable[[dict], None] | None = None,
    map_runs: Callable[..., Iterable[dict]] | None = None,
) -> dict:
    """Returns the reproduce suite's results over ``seeds``. map_runs(function, items)
    may spread the runs over workers (it must yield results in order); by default they run
    one after another in this process."""
    if map_runs is None:
        runs_iter = (reproduce_one(config, seed, threads) for seed in seeds)
    else:
        runs_iter = map_runs(reproduce_one, [(config, seed, threads) for seed in seeds])
    runs = []
    for run in runs_iter:
        runs.append(run)
        if progress is not None:
            progress(run)
    won = [r for r in runs if r["success"]]
    lo, hi = wilson_interval(len(won), len(runs))
    first = sum(r["first_iteration_standing"] > 0 for r in runs)
    return {
        "runs": len(runs),
        "successes": len(won),
        "success_rate": len(won) / len(runs) if runs else 0.0,
        "success_rate_95ci": [lo, hi],
        "iterations_to_success": _spread(r["iterations"] for r in won),
        "evaluations_to_success": _spread(r["evaluations"] for r in won),
        "wall_s_per_run": _spread(r["wall_s"] for r in runs),
        "simulated_skeleton_s_per_wall_s": _spread(r["simulated_skeleton_s_per_wall_s"] for r in runs),
        "first_iteration_success_rate": first / len(runs) if runs else 0.0,
        "first_iteration_all_standing": sum(r["first_iteration_standing"] == config.evolution.population for r in runs),
        "per_run": runs,
    }


def _fmt(value, digits: int = 0) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def reproduce_markdown(res: dict) -> str:
    it, ev, wall = res["iterations_to_success"], res["evaluations_to_success"], res["wall_s_per_run"]
    lo, hi = res["success_rate_95ci"]
    rows = [
        ("runs", str(res["runs"]), PAPER["runs"]),
        (
            "success rate",
            f"{100 * res['success_rate']:.0f} % ({res['successes']}/{res['runs']}, "
            f"95 % CI {100 * lo:.0f}-{100 * hi:.0f} %)",
            PAPER["success_rate"],
        ),
        (
            "iterations to success: min / median / p90 / max",
            f"{_fmt(it['min'])} / {_fmt(it['median'], 1)} / {_fmt(it['p90'], 1)} / {_fmt(it['max'])}",
            f"max {PAPER['max_iterations']}; the example: {PAPER['example_iterations']}",
        ),
        (
            "evaluations to success: min / median / p90 / max",
            f"{_fmt(ev['min'])} / {_fmt(ev['median'], 1)} / {_fmt(ev['p90'], 1)} / {_fmt(ev['max'])}",
            "-",
        ),
        ("wall time per run, median (max)", f"{_fmt(wall['median'], 2)} s ({_fmt(wall['max'], 2)} s)", "-"),
        (
            "simulated skeleton-seconds per wall second, median",
            f"{_fmt(res['simulated_skeleton_s_per_wall_s']['median'], 0)} (10 = real time for 10 skeletons)",
            PAPER["speed"],
        ),
        (
            "runs with a standing skeleton after iteration 1",
            f"{100 * res['first_iteration_success_rate']:.0f} %",
            PAPER["first_iteration_success"],
        ),
    ]
    return _table(("", "skelevo", "paper"), rows)


# --- bodies --------------------------------------------------------------------------

# The benchmark's sweep of bodies (issue 11, "any body"): the shipped default and its
# neck variant, and six generated bodies spanning sex, stature 1.50-2.00 m and mass
# 45-120 kg (light and heavy for their height, the tall-thin and the short-light ends).
SWEEP_SHIPPED = ("adult-male", "adult-male-neck")
SWEEP_GENERATED = (
    ("female", 1.50, 45.0),
    ("female", 1.70, 65.0),
    ("female", 1.80, 95.0),
    ("male", 1.65, 60.0),
    ("male", 1.90, 70.0),
    ("male", 2.00, 120.0),
)


def sweep_skeletons(directory: Path) -> list[str]:
    """Returns the sweep's skeletons (shipped names, then generated files written into
    ``directory`` as NAME.skeleton.toml), in the sweep's order."""
    from skelevo.anthropometry import generate, to_toml

    names = list(SWEEP_SHIPPED)
    for sex, stature, mass in SWEEP_GENERATED:
        name = f"{sex}-{stature:g}m-{mass:g}kg"
        path = Path(directory) / f"{name}.skeleton.toml"
        path.write_text(to_toml(generate(stature, mass, sex, name=name)))
        names.append(str(path))
    return names


def body_row(skeleton: str, res: dict) -> dict:
    """Returns one body's line of the bodies suite from its reproduce results: success
    count, per stage the median and max iterations over the runs that got through it, the
    whole task's median evaluations and wall time, and each seed's figures."""
    runs = res["per_run"]
    stages: dict[str, list[int]] = {}
    for run in runs:
        for stage in run.get("stages", [{"name": "rise", **run}]):
            if stage["success"]:
                stages.setdefault(stage["name"], []).append(stage["iterations"])
    won = [r for r in runs if r["success"]]
    return {
        "skeleton": Path(skeleton).name.removesuffix(".skeleton.toml"),
        "runs": len(runs),
        "successes": len(won),
        "stage_iterations": {
            name: {"median": float(np.median(its)), "max": int(max(its)), "runs": len(its)}
            for name, its in stages.items()
        },
        "evaluations_median": float(np.median([r["evaluations"] for r in won])) if won else None,
        "wall_s_median": float(np.median([r["wall_s"] for r in runs])),
        "failed_seeds": [r["seed"] for r in runs if not r["success"]],
        # Per seed, so that sweeps over other seeds combine into one table.
        "seeds": [
            {
                "seed": r["seed"],
                "success": r["success"],
                "stage_iterations": {s["name"]: s["iterations"] for s in r.get("stages", [{"name": "rise", **r}])},
                "evaluations": r["evaluations"],
                "wall_s": r["wall_s"],
            }
            for r in runs
        ],
    }


def bodies_markdown(task: str, rows: list[dict]) -> str:
    header = (
        "body",
        "succeed",
        "iterations per stage: median (max)",
        "evaluations, median",
        "wall, median",
        "failed seeds",
    )
    lines = []
    for row in rows:
        per_stage = ", ".join(
            f"{name} {_fmt(it['median'], 1)} ({it['max']})" for name, it in row["stage_iterations"].items()
        )
        lines.append(
            (
                row["skeleton"],
                f"{row['successes']}/{row['runs']}",
                per_stage or "-",
                _fmt(row["evaluations_median"]),
                f"{row['wall_s_median']:.1f} s",
                ", ".join(map(str, row["failed_seeds"])) or "-",
            )
        )
    return f"Task `{task}`:\n\n" + _table(header, lines)


# --- realism -------------------------------------------------------------------------


def realism_one(config: Config, seed: int, threads: int) -> dict:
    """Returns one run's outcome and the realism measures of its best motion (the best
    member of its last iteration), as ``skelevo run`` records them in best.realism."""
    from skelevo.realism import measure_getup, measure_population

    config = config.model_copy(update={"seed": seed})
    started = time.perf_counter()
    getup, stage_iterations = None, None
    if config.stages:  # stage by stage; the measures of the last stage's best, as best.realism
        from skelevo.stages import handed_over, run_stages

        runs = run_stages(config, None, threads=threads)
        result, scene = runs[-1].result, runs[-1].scene
        success = len(runs) == len(config.stages) and result.success
        iterations, evaluations = sum(r.result.iterations for r in runs), sum(r.result.evaluations for r in runs)
        stage_iterations = {r.name: r.result.iterations for r in runs}  # as bench bodies names them
        if success:
            getup = measure_getup(handed_over(runs))
    else:
        with Evaluator(config, threads=threads) as evaluator:
            result = evolve(evaluator, config)
        scene, success, iterations, evaluations = evaluator.scene, result.success, result.iterations, result.evaluations
    last = result.history[-1]
    [measures] = measure_population(scene, last.forces[last.best][None, :], threads)
    return {
        "seed": seed,
        "success": success,
        "iterations": iterations,
        **({"stage_iterations": stage_iterations} if stage_iterations is not None else {}),
        "evaluations": evaluations,
        "wall_s": time.perf_counter() - started,
        "best_standing": bool(last.standing[last.best]),
        "realism": None if measures is None else measures.to_json(),
        **({"getup": getup.to_json()} if getup is not None else {}),
    }


def realism(config: Config, seeds: list[int], threads: int, progress: Callable[[dict], None] | None = None) -> dict:
    """Returns the realism suite over ``seeds``: per run, and the median and worst of
    each measure over the runs that succeeded (a failed staged run ends short of the stand)."""
    runs = []
    for seed in seeds:
        runs.append(realism_one(config, seed, threads))
        if progress is not None:
            progress(runs[-1])
    standing = [r["realism"] for r in runs if r["success"] and r["realism"] is not None]

    def spread(values: list[float], worst: str) -> dict:
        v = np.array([x for x in values if x is not None], dtype=float)
        if not v.size:
            return {"median": None, "worst": None, "measured": 0}
        worst_value = v.max() if worst == "max" else v.min()
        return {"median": float(np.median(v)), "worst": float(worst_value), "measured": int(v.size)}

    summary = {
        "foot_slide_m": spread([max(r["foot_slide_m"]) for r in standing], "max"),
        "steps": spread([r["steps"] for r in standing], "max"),
        "deepest_overlap_m": spread([r["deepest_overlap_m"] for r in standing], "max"),
        "rise_duration_s": spread([r["rise_duration_s"] for r in standing], "max"),
        "peak_hip_flexion_deg": spread([r["peak_hip_flexion_deg"] for r in standing], "max"),
        "peak_knee_flexion_deg": spread([r["peak_knee_flexion_deg"] for r in standing], "max"),
        "peak_trunk_flexion_deg": spread([r["peak_trunk_flexion_deg"] for r in standing], "max"),
        "jitter_rad_s2": spread([r["jitter_rad_s2"] for r in standing], "max"),
        "tone_work_J_per_kg": spread([r["tone_work_J_per_kg"] for r in standing], "max"),
        "impulse_bw": spread([r["impulse_bw"] for r in standing], "max"),
    }
    getups = [r["getup"] for r in runs if r.get("getup")]
    if getups:  # a staged task: its whole get-up, as people's floor-to-stand is timed
        summary["getup_duration_s"] = spread([g["duration_s"] for g in getups], "max")
        summary["getup_still_s"] = spread([g["still_s"] for g in getups], "max")
    return {
        "runs": len(runs),
        "successes": sum(r["success"] for r in runs),
        "best_standing": len(standing),
        "summary": summary,
        "human": HUMAN_FIGURES,
        "per_run": runs,
    }


def realism_markdown(res: dict) -> str:
    units = {"foot_slide_m": "m (the worse foot)", "steps": "", "deepest_overlap_m": "m", "rise_duration_s": "s",
             "peak_hip_flexion_deg": "deg", "peak_knee_flexion_deg": "deg", "peak_trunk_flexion_deg": "deg",
             "jitter_rad_s2": "rad/s^2", "tone_work_J_per_kg": "J/kg", "impulse_bw": "x body weight x 1 s",
             "getup_duration_s": "s, the whole staged get-up", "getup_still_s": "s of it at rest"}  # fmt: skip
    rows = [
        (
            f"{name} ({unit})" if unit else name,
            f"{_fmt(v['median'], 3)}",
            f"{_fmt(v['worst'], 3)}",
            res["human"].get(name, "-"),
        )  # fmt: skip
        for name, unit in units.items()
        if name in res["summary"]
        for v in [res["summary"][name]]
    ]
    head = f"the best motions of the {res['successes']} of {res['runs']} runs that succeeded\n\n"
    return head + _table(("measure", "median", "worst", "people"), rows)


# --- difficulty ----------------------------------------------------------------------


def difficulty_samples(evaluator: Evaluator, n_random: int, rng: np.random.Generator, batch: int = 100) -> dict:
    """Returns the zero force vector's and ``n_random`` uniform random vectors' records
    (forces, fitness, whether each stands) with the standing rate and its 95 % interval."""
    plan = evaluator.plan
    genomes = np.vstack([np.zeros((1, plan.size)), plan.sample(rng, n_random)])
    samples = []
    for start in range(0, len(genomes), batch):
        chunk = genomes[start : start + batch]
        fit = evaluator(chunk)
        metrics = {k: getattr(fit, k) for k in PER_SKELETON}
        reasons = [fit.reason(j) for j in range(len(chunk))]
        for j in range(len(chunk)):
            kind = "zero" if start + j == 0 else "random"
            samples.append({"kind": kind, **skeleton_record(metrics, reasons, chunk, j)})
    standing = sum(bool(s["standing"]) for s in samples[1:])
    lo, hi = wilson_interval(standing, n_random)
    summary = {
        "zero_stands": bool(samples[0]["standing"]),
        "zero_outcome": samples[0]["outcome"],
        "random_samples": n_random,
        "random_standing": standing,
        "random_standing_rate": standing / n_random if n_random else 0.0,
        "random_standing_rate_95ci": [lo, hi],
    }
    return {"summary": summary, "active_bones": list(plan.bones), "samples": samples}


def difficulty(config: Config, n_random: int, seed: int, threads: int) -> dict:
    """Returns the difficulty suite's results (the summary; samples are left out)."""
    with Evaluator(config, threads=threads) as evaluator:
        return difficulty_samples(evaluator, n_random, np.random.default_rng(seed))["summary"] | {"seed": seed}


def difficulty_markdown(res: dict) -> str:
    lo, hi = res["random_standing_rate_95ci"]
    rows = [
        ("zero force vector", "stands" if res["zero_stands"] else f"does not stand ({res['zero_outcome']})"),
        (
            f"{res['random_samples']} uniform random vectors (seed {res['seed']})",
            f"{res['random_standing']} stand: {100 * res['random_standing_rate']:.1f} % "
            f"(95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)",
        ),
    ]
    return _table(("force vectors", "result"), rows)


# --- throughput and scaling ----------------------------------------------------------


def _raw_controls(evaluator: Evaluator, genomes: np.ndarray, nstep: int) -> np.ndarray:
    """Returns the controls skelevo applies, for ``nstep`` steps: (n x nstep x ncontrol)."""
    scene = evaluator.scene
    window = min(scene.window_steps, nstep)
    controls = np.empty((len(genomes), nstep, scene.model.nu + 6 * scene.model.nbody))
    controls[:, :window] = scene.window_controls(genomes, window)
    controls[:, window:, : scene.model.nu] = scene.standing_ctrl
    controls[:, window:, scene.model.nu :] = 0.0
    return controls


def throughput(config: Config, threads: int, population: int, repetitions: int, seed: int = 0) -> dict:
    """Returns simulated steps per second of skelevo's evaluator (simulation, early stop,
    fitness) and of raw ``mujoco.rollout`` on the same model, initial state and controls
    for the same mean number of steps per skeleton, with the same threads. The two are
    timed alternately, ``repetitions`` times each, in this process."""
    from skelevo.simulation import CONTROL_SPEC

    with Evaluator(config, threads=threads) as evaluator:
        scene, sim = evaluator.scene, evaluator.simulator
        genomes = scene.plan.sample(np.random.default_rng(seed), population)
        before = sim.steps_simulated
        evaluate(sim, evaluator.goal, genomes)  # warm-up; fixes the step count
        steps = sim.steps_simulated - before
        nstep = int(round(steps / population))
        controls = _raw_controls(evaluator, genomes, nstep)
        initial = np.tile(scene.seated_state, (population, 1))
        model = scene.model
        datas = [mujoco.MjData(model) for _ in range(sim.threads)]
        warm = np.zeros((population, model.nv))
        skelevo_s, raw_s = [], []
        with mujoco.rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:

            def raw() -> None:
                pool.rollout([model] * population, datas, initial, controls, control_spec=CONTROL_SPEC, nstep=nstep,
                             initial_warmstart=warm)  # fmt: skip

            raw()  # warm-up
            for _ in range(repetitions):
                t = time.perf_counter()
                evaluate(sim, evaluator.goal, genomes)
                skelevo_s.append(time.perf_counter() - t)
                t = time.perf_counter()
                raw()
                raw_s.append(time.perf_counter() - t)
    skelevo_rate = steps / float(np.median(skelevo_s))
    raw_rate = population * nstep / float(np.median(raw_s))
    return {
        "threads": threads,
        "population": population,
        "repetitions": repetitions,
        "skelevo_steps": steps,
        "raw_steps": population * nstep,
        "skelevo_s": skelevo_s,
        "raw_s": raw_s,
        "skelevo_steps_per_s": skelevo_rate,
        "raw_steps_per_s": raw_rate,
        "ratio": skelevo_rate / raw_rate,
        "skelevo_us_per_step": 1e6 / skelevo_rate,
        "raw_us_per_step": 1e6 / raw_rate,
    }


def throughput_markdown(rows: list[dict]) -> str:
    base = {r["threads"]: r for r in rows}.get(1)
    lines = []
    for r in rows:
        speedup = "-" if base is None else f"{r['skelevo_steps_per_s'] / base['skelevo_steps_per_s']:.2f}×"
        raw_speedup = "-" if base is None else f"{r['raw_steps_per_s'] / base['raw_steps_per_s']:.2f}×"
        lines.append(
            (
                str(r["threads"]),
                f"{r['skelevo_steps_per_s']:,.0f} ({r['skelevo_us_per_step']:.1f} µs)",
                f"{r['raw_steps_per_s']:,.0f} ({r['raw_us_per_step']:.1f} µs)",
                f"{r['ratio']:.3f}",
                speedup,
                raw_speedup,
            )
        )
    header = (
        "threads",
        "skelevo steps/s (per step)",
        "raw rollout steps/s (per step)",
        "skelevo / raw",
        "skelevo vs 1 thread",
        "raw vs 1 thread",
    )
    return _table(header, lines)


# --- run: the command itself -----------------------------------------------------------


def run_command(repetitions: int, extra_args: list[str]) -> dict:
    """Returns wall time, CPU time and peak resident memory of ``skelevo run`` with
    ``extra_args`` (by default the whole run: experiment, exports, video, film strip and
    report) in fresh processes (the interpreter's start and imports included),
    ``repetitions`` times, with the load average (1 min) before and after each, since a
    shared machine's wall times mean little without it."""
    walls, cpus, loads, peaks, exits = [], [], [], [], []
    with tempfile.TemporaryDirectory(prefix="skelevo-bench-") as tmp:
        for i in range(repetitions):
            out = Path(tmp) / f"run{i}"
            cmd = [sys.executable, "-m", "skelevo", "run", "--out", str(out), *extra_args]
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            load_before = os.getloadavg()[0]
            t = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            walls.append(time.perf_counter() - t)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            loads.append([load_before, os.getloadavg()[0]])
            # User and system time of the run and of its children (ffmpeg), all cores.
            cpus.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
            exits.append(proc.returncode)
            # ru_maxrss of children is the largest child so far (KiB on Linux): a child
            # that peaks lower than an earlier one is not seen, which only matters for the
            # maximum, the figure reported.
            peaks.append(max(before.ru_maxrss, after.ru_maxrss) / 1024)
    return {
        "repetitions": repetitions,
        "args": extra_args,
        "wall_s": walls,
        "wall_s_median": float(np.median(walls)),
        "cpu_s": cpus,
        "cpu_s_median": float(np.median(cpus)),
        "load_1min_before_after": loads,
        "peak_rss_mib": float(max(peaks)),
        "exit_status": exits,
    }


def run_markdown(res: dict) -> str:
    loads = [load for pair in res["load_1min_before_after"] for load in pair]
    rows = [
        ("command", "`" + " ".join(["skelevo", "run", *res["args"]]) + "`"),
        (f"wall time, median of {res['repetitions']}", f"{res['wall_s_median']:.2f} s"),
        ("wall times (min, max)", f"{min(res['wall_s']):.2f}, {max(res['wall_s']):.2f} s"),
        ("wall times", ", ".join(f"{w:.2f}" for w in res["wall_s"]) + " s"),
        ("CPU time (user + system, all cores), median", f"{res['cpu_s_median']:.2f} s"),
        ("load average (1 min) before and after the runs", f"{min(loads):.2f}-{max(loads):.2f}"),
        ("peak resident memory", f"{res['peak_rss_mib']:.0f} MiB"),
        ("exit status", ", ".join(map(str, res["exit_status"]))),
    ]
    return _table(("", "measured"), rows)


# --- records --------------------------------------------------------------------------


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def commit() -> str:
    """Returns the git commit of the source tree (with '+dirty' for local changes), or
    'unknown' outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, check=True)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def cpu_model() -> str:
    """Returns the processor's name as the OS reports it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or "unknown"


def machine() -> dict:
    """Returns what the figures depend on: processor, cores, versions."""
    from skelevo.results import machine_info

    return machine_info() | {"cpu": cpu_model(), "cores": os.cpu_count()}
