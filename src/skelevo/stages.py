"""Staged tasks: a start and an ordered list of stages, learned stage by stage.

Each stage is a whole config (``config.stage_config``): its key pose is the tone's
target, its burst(s) of impulses have their own genes, its goal is a region per named
part and floor contacts (or the paper's B1-B3), held static for its ``hold_time``.
Stage 1 starts from the task's start; stage k+1 from where the best skeleton of stage k's
last iteration settled (after its hold, or with ``hand_over = "at_rest"`` where the hold
began), with the tone holding stage k's key pose. Each
stage runs the configured optimizer until its goal is met (for the paper's: every
skeleton of the population) or its iteration limit; the run fails at the first stage
that does not succeed.

A stage whose ``forces.active_bones`` is "auto" (``skelevo run --auto-bones``) screens
its bones at its own start (``skelevo.bone_screen``, generator [seed, 1, k]); with
``evolution.polish`` the last stage's population is polished once it succeeds
(``skelevo.polish``). Any backend runs the stages (``open_backend``: threads or Ray).

Run directory: ``seated_state.npy`` is stage 1's start, ``stage-K-start.npy`` stage K's
(K >= 2), ``stage-K.bone-screen.json`` what stage K's screen chose and spent,
``stage-K.checkpoint.json`` the ask/tell history of stage K. A resumed run
replays every stored stage without simulating (one simulation of each finished stage's
best genome regenerates the next stage's start, checked against the stored one), so it
ends with the same result as an uninterrupted run.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skelevo import rundir
from skelevo.checkpoint import load_checkpoint, save_checkpoint, saved_iteration
from skelevo.config import Config, PoseConfig, line_of, stage_config
from skelevo.errors import ConfigError
from skelevo.evaluator import Backend, Evaluator, KeptMotion
from skelevo.evolution import EvolutionResult, evolve, replay
from skelevo.initial_pose import checked_pose, key_pose
from skelevo.model import build_model
from skelevo.optimizers import Iteration, make_optimizer
from skelevo.polish import PolishResult, polish_line, polish_run
from skelevo.record import StageRecord
from skelevo.results import jsonable, machine_info, outcome_record, resumed_timings, write_json, write_npy
from skelevo.simulation import Scene, Simulator, StageStart
from skelevo.skeleton import load_skeleton
from skelevo.start_pose import check_posture
from skelevo.tasks import load_task


def checkpoint_name(k: int) -> str:
    """Returns the checkpoint file of stage k (0-based)."""
    return f"stage-{k + 1}.checkpoint.json"


def start_file(k: int) -> str:
    """Returns the file holding the start state of stage k (0-based)."""
    return "seated_state.npy" if k == 0 else f"stage-{k + 1}-start.npy"


def screen_name(k: int) -> str:
    """Returns the file recording what stage k's (0-based) bone screen chose and spent."""
    return f"stage-{k + 1}.bone-screen.json"


def stage_index(config: Config, key: str) -> int:
    """Returns the 0-based index of a stage named by its name or 1-based number."""
    names = [s.name for s in config.stages]
    if key in names:
        return names.index(key)
    if key.isdigit() and 1 <= int(key) <= len(names):
        return int(key) - 1
    raise ConfigError(f"the task's stages are 1..{len(names)} or {', '.join(names)}", field="stage", value=key)


def check_stages(config: Config) -> list[Config]:
    """Returns every stage's config, its key pose checked against the skeleton (ConfigError
    naming stages[k].key_pose), before anything is simulated or written."""
    configs = [stage_config(config, k) for k in range(len(config.stages))]
    built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
    for k, stage in enumerate(config.stages):
        try:
            if stage.key_pose.posture is None:
                checked_pose(built, stage.key_pose, f"stages[{k + 1}].key_pose")
            else:
                check_posture(stage.key_pose.posture, f"stages[{k + 1}].key_pose.posture")
        except ConfigError as exc:
            raise ConfigError(_in_task_file(config, k, str(exc))) from None
        if configs[k].evolution.population != config.evolution.population:
            raise ConfigError(f"stages[{k + 1}].evolution.population: every stage has the task's population")
    return configs


def with_bones(config: Config, bones: Sequence[int]) -> Config:
    """Returns a stage's config with the active bones a run chose for it, when it says
    "auto" (as is otherwise)."""
    if config.forces.active_bones != "auto":
        return config
    return config.model_copy(update={"forces": config.forces.model_copy(update={"active_bones": list(bones)})})


def ran_config(config: Config, k: int, stage: StageRecord) -> Config:
    """Returns stage k's (0-based) config as a finished run ran it (its screened bones)."""
    return with_bones(stage_config(config, k), stage.active_bones)


def screened(stage_cfg: Config, start: StageStart | None, seed: int, k: int) -> tuple[Config, dict | None]:
    """Returns stage k's config with its bones chosen by the screen at its start when it
    says "auto" (generator [seed, 1, k]), and the screen's record (None: bones listed)."""
    from skelevo.bone_screen import screen

    return screen(stage_cfg, np.random.default_rng([seed, 1, k]), start)


def stage_key_pose(config: Config, k: int) -> PoseConfig:
    """Returns stage k's (0-based) key pose as angles: found for the body when it names a
    posture (the same as the stage's scene finds)."""
    stage_cfg = stage_config(config, k)
    built = build_model(load_skeleton(stage_cfg.skeleton), stage_cfg.physics, stage_cfg.tone)
    return key_pose(built, stage_cfg)[0]


def _in_task_file(config: Config, k: int, message: str) -> str:
    """Returns a message about stage k's key pose naming the task file and its line, when
    the stages are the task file's (not set by a config file)."""
    document, source, text = load_task(config.task)
    if [s.get("name") for s in document.get("stages", [])] != [s.name for s in config.stages]:
        return message
    key, rest = message.split(": ", 1)
    return f"{source}: {key}{line_of(text, ('stages', k, 'key_pose'))}: {rest}"


def next_start(evaluator: Backend, result: EvolutionResult, hand_over: str = "held") -> StageStart:
    """Returns where the next stage starts: the settled end of the best skeleton of this
    stage's last iteration (simulated once more: the simulation is deterministic)."""
    last = result.history[-1]
    return settled_end(evaluator, last.forces[last.best], hand_over)


def rested_rows(scene: Scene, hand_over: str) -> int:
    """Returns how many of the last rows of a stage's settled motion come after its hand-over
    (StageConfig.hand_over): "at_rest", the hold's after its first still step; else none."""
    return scene.held_steps - 1 if hand_over == "at_rest" else 0


def settled_end(evaluator: Backend, genome: np.ndarray, hand_over: str = "held") -> StageStart:
    """Returns where one genome's motion (n_genes,) hands over (StageConfig.hand_over: after
    its hold, or where the hold began) as the start of the next stage, its time set to 0,
    with the tone holding this stage's key pose (as angles: found for the body when it
    names a posture). Simulated in this process, wherever the backend's evaluations run
    (the same physics, bit for bit, on any number of threads)."""
    rested = rested_rows(evaluator.scene, hand_over)
    simulator = Simulator(evaluator.scene, threads=1)
    try:
        outcome = simulator.run(np.asarray(genome, dtype=float)[None], keep_trajectory=rested > 0)
    finally:
        simulator.close()
    state = (outcome.trajectory[0][-1 - rested] if rested else outcome.final_state[0]).copy()
    state[0] = 0.0  # mjSTATE_FULLPHYSICS begins with the time
    return StageStart(state, evaluator.scene.key_pose)


def handed_over(runs: list[StageRun]) -> list[tuple[Scene, np.ndarray, int]]:
    """Returns each stage's scene, the genome (n_genes,) N·s of the best it handed over (of
    the last stage, its best, after polish the polished best) and how many of its motion's
    last rows come after the hand-over (``rested_rows``; the last stage's: none): the staged
    run's whole motion (``realism.measure_getup``)."""
    return [
        (run.scene, run.best, rested_rows(run.scene, run.hand_over) if k + 1 < len(runs) else 0)
        for k, run in enumerate(runs)
    ]


def _check_or_store(out: Path, k: int, state: np.ndarray, resuming: bool) -> None:
    path = out / start_file(k)
    if resuming and path.is_file():
        rundir.check_stored_state(path, state, f"the start of stage {k + 1}", "cannot resume")
    write_npy(path, state)


@dataclass
class StageRun:
    """One stage as run: its config, evolution result and time spent, s."""

    name: str
    config: Config
    result: EvolutionResult
    active_bones: list[int]
    wall_s: float
    simulated_steps: int
    scene: Scene  # where it ran: its start, key pose and goal
    bone_screen: dict | None = None  # what its screen chose and spent (active_bones "auto")
    polished: PolishResult | None = None  # of the last stage, with evolution.polish
    kept: dict[bytes, KeptMotion] | None = None  # with keep: the motions its evaluations kept
    hand_over: str = "held"  # StageConfig.hand_over

    @property
    def best(self) -> np.ndarray:
        """Returns the genome (n_genes,) N·s of its best: of the last iteration, or polished."""
        if self.polished is not None:
            return self.polished.population[self.polished.best]
        last = self.result.history[-1]
        return last.forces[last.best]


def stage_header(k: int, n: int, name: str) -> str:
    """Returns the line that opens a stage in the iteration table."""
    return f"--- stage {k + 1} of {n}: {name} ---"


def _quiet(_) -> None:
    """Drops a message or row: a library says nothing unless asked."""


def threads_backend(threads: int | None = None) -> Callable[[Config, StageStart | None], Backend]:
    """Returns what opens a stage's evaluator in this process (native threads; None: the config's)."""
    return lambda stage_cfg, start: Evaluator(stage_cfg, threads=threads, start=start)


def run_stages(
    config: Config,
    out: Path | None,
    resuming: bool = False,
    threads: int | None = None,
    on_row: Callable[[Iteration], None] = _quiet,
    on_message: Callable[[str], None] = _quiet,
    open_backend: Callable[[Config, StageStart | None], Backend] | None = None,
    keep: bool = False,
) -> list[StageRun]:
    """Runs (or resumes) the stages of a staged config in ``out``; returns the stages run,
    up to the first that did not succeed. on_message gets the line opening each stage
    (``stage_header``) and the lines of its bone screen and polish, on_row each row of its
    iteration table (those replayed from its checkpoint included, so each stage's table
    starts at iteration 1). open_backend(stage config, start): a stage's evaluator
    (default: ``threads_backend(threads)``). keep: each stage keeps the motions its
    evaluations simulated (``StageRun.kept``; not on Ray). KeyboardInterrupt passes through after the
    last checkpoint is written. out None: nothing is written (a benchmark's run)."""
    configs = check_stages(config)
    open_backend = open_backend or threads_backend(threads)
    runs: list[StageRun] = []
    start: StageStart | None = None
    for k, stage_cfg in enumerate(configs):
        on_message(stage_header(k, len(configs), config.stages[k].name))
        stage_cfg, screen = _stage_bones(config, k, stage_cfg, start, out, resuming, on_message)
        run, start = _run_stage(config, k, stage_cfg, start, out, resuming, open_backend, keep, on_row, on_message)
        run.bone_screen = screen
        runs.append(run)
        if not run.result.success:
            break
    return runs


def _stage_bones(
    config: Config,
    k: int,
    stage_cfg: Config,
    start: StageStart | None,
    out: Path | None,
    resuming: bool,
    on_message: Callable[[str], None],
) -> tuple[Config, dict | None]:
    """Returns stage k's config with its bones chosen when it says "auto", and the
    screen's record: screened at its start and written to ``screen_name(k)``, or, resuming,
    read back from there (the screen is deterministic; reading it saves its evaluations)."""
    if stage_cfg.forces.active_bones != "auto":
        return stage_cfg, None
    path = None if out is None else out / screen_name(k)
    if resuming and path is not None and path.is_file():
        try:
            screen = json.loads(path.read_text())
            return with_bones(stage_cfg, [int(b) for b in screen["active_bones"]]), screen
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"{path}: cannot read ({exc}); cannot resume") from None
    stage_cfg, screen = screened(stage_cfg, start, config.seed, k)
    on_message(f"bone screen: {screen['evaluations']} evaluations chose active bones {screen['active_bones']}")
    if path is not None:  # the screen built the stage's scene: its start and bones are good
        rundir.make_dir(out)
        write_json(path, jsonable(screen))
    return stage_cfg, screen


def _run_stage(
    config: Config,
    k: int,
    stage_cfg: Config,
    start: StageStart | None,
    out: Path | None,
    resuming: bool,
    open_backend: Callable[[Config, StageStart | None], Backend],
    keep: bool,
    on_row: Callable[[Iteration], None],
    on_message: Callable[[str], None],
) -> tuple[StageRun, StageStart | None]:
    """Runs stage k (0-based) from ``start`` (and, the last, its polish); returns it and
    the next stage's start (None when it failed or is the last)."""
    started = time.perf_counter()
    with open_backend(stage_cfg, start) as evaluator:
        scene = evaluator.scene
        keeping = keep and isinstance(evaluator, Evaluator)  # Ray's evaluators keep no motions
        if keeping:
            evaluator.keep_motions()
        if out is not None and k == 0:  # made only now: a start or bones that fail leave nothing
            rundir.make_dir(out)
            rundir.start(out, config, scene.seated_state, resuming, scene.found_start)
        elif out is not None:
            _check_or_store(out, k, scene.seated_state, resuming)
        optimizer = make_optimizer(scene.plan, stage_cfg.evolution, np.random.default_rng([config.seed, k]))
        name = checkpoint_name(k)
        checkpoint = load_checkpoint(out, stage_cfg, optimizer.name, scene.plan.size, name) if resuming else None
        earlier = checkpoint.timings if checkpoint else None

        def timings() -> dict:
            return resumed_timings(earlier, started, evaluator)

        def on_iteration(row, so_far) -> None:
            if out is not None:
                save_checkpoint(out, stage_cfg, optimizer, so_far, timings(), name)
            on_row(row)

        so_far = replay(optimizer, checkpoint.steps if checkpoint else ())
        if checkpoint:
            checkpoint.check_replay(optimizer, so_far)
        for row in so_far.history:
            on_row(row)
        result = evolve(evaluator, optimizer, on_iteration=on_iteration, resume=so_far)
        last = k + 1 == len(config.stages)
        hand_over = config.stages[k].hand_over
        following = next_start(evaluator, result, hand_over) if result.success and not last else None
        polished = None
        if keeping:
            evaluator.keep_motions(False)  # the polish's genomes are no member of the iterations
        if last and result.success and stage_cfg.evolution.polish:
            polished = polish_run(evaluator, scene.plan, stage_cfg, result)
            on_message(polish_line(result, polished))
        spent = timings()
    run = StageRun(
        config.stages[k].name,
        stage_cfg,
        result,
        list(scene.plan.bones),
        spent["wall_s"],
        spent["simulated_steps"],
        scene,
        polished=polished,
        kept=evaluator.motions if keeping else None,
        hand_over=hand_over,
    )
    return run, following


def saved_stage(out: Path) -> tuple[int, int]:
    """Returns (stage, iteration) of the last checkpoint in a staged run's directory
    (1-based; (0, 0): none yet)."""
    k = 0
    while (Path(out) / checkpoint_name(k)).is_file():
        k += 1
    return (k, saved_iteration(out, checkpoint_name(k - 1))) if k else (0, 0)


def staged_record(config: Config, runs: list[StageRun], extra: dict) -> dict:
    """Returns result.json of a staged run: totals, the last stage run's best and history
    (each row naming its stage) for the tools that read one history, and per stage its
    name, success, iterations, evaluations, best genome, start state file and history."""
    stages = []
    for k, run in enumerate(runs):
        result = run.result
        stages.append(
            {
                "name": run.name,
                "success": result.success,
                "iterations": result.iterations,
                "evaluations": result.evaluations,
                "diverged_evaluations": result.diverged,
                "active_bones": run.active_bones,
                **({"bone_screen": run.bone_screen} if run.bone_screen else {}),
                "start_state": start_file(k),
                **({"key_pose": run.scene.found_key_pose} if run.scene.found_key_pose is not None else {}),
                **outcome_record(result),
            }
        )
    success = len(runs) == len(config.stages) and runs[-1].result.success
    return {
        "success": success,
        "failed_stage": None if success else runs[-1].name,
        "iterations": sum(s["iterations"] for s in stages),
        "evaluations": sum(s["evaluations"] for s in stages),
        "diverged_evaluations": sum(s["diverged_evaluations"] for s in stages),
        "seed": config.seed,
        "population_size": config.evolution.population,
        "active_bones": stages[-1]["active_bones"],
        "best": stages[-1]["best"],
        "standing_at_end": stages[-1]["standing_at_end"],
        "history": [{"stage": s["name"], **row} for s in stages for row in s["history"]],
        "stages": stages,
        "timings": {  # what may differ between an uninterrupted and a resumed run
            "wall_s": sum(run.wall_s for run in runs),
            "simulated_steps": sum(run.simulated_steps for run in runs),
            "stages": [{"name": r.name, "wall_s": r.wall_s, "simulated_steps": r.simulated_steps} for r in runs],
        },
        "machine": machine_info(),
        **extra,
        "config": config.model_dump(),
    }


def chained_starts(
    config: Config, stages: Sequence[StageRecord], run_dir: Path | None, threads: int | None = 1
) -> list[StageStart | None]:
    """Returns the start of each of a finished run's stages (None: stage 1, the task's
    start), regenerated by simulating each stage's best genome from its own start, and
    checked against the run directory's stored start files (ConfigError if one differs)."""
    starts: list[StageStart | None] = [None]
    for k, stage in enumerate(stages[:-1]):
        if not stage.success:
            break
        with Evaluator(ran_config(config, k, stage), threads=threads, start=starts[-1]) as evaluator:
            forces = stage.best.forces
            if forces.shape != (evaluator.scene.plan.size,):
                raise ConfigError(f"{run_dir}: result.json's stage {k + 1} best has {forces.size} forces")
            start = settled_end(evaluator, forces, config.stages[k].hand_over)
        if run_dir is not None:
            path = Path(run_dir) / start_file(k + 1)
            rundir.check_stored_state(path, start.state, f"the start of stage {k + 2}", "cannot replay")
        starts.append(start)
    return starts


def stage_evaluator(config: Config, k: int, from_dir: Path | None = None, threads: int | None = None) -> Evaluator:
    """Returns the evaluator of stage k (0-based) of a staged config, to measure its
    difficulty. Stage 1 starts from the task's start; a later stage from the start stored
    in a run directory of this task (``from_dir``: its ``stage-K-start.npy``) or, without
    one, from chaining the zero vector through the stages before it (each stage's zero
    vector's end is the next one's start)."""
    check_stages(config)
    start: StageStart | None = None
    if k > 0 and from_dir is not None:
        path = Path(from_dir) / start_file(k)
        try:
            state = np.load(path, allow_pickle=False)
        except (OSError, ValueError):
            reached = f"did the run reach stage {k + 1}?"
            raise ConfigError(f"cannot read {start_file(k)} ({reached})", field="from_dir", value=from_dir) from None
        start = StageStart(state, stage_key_pose(config, k - 1))
    else:
        for j in range(k):
            stage_cfg = screened(stage_config(config, j), start, config.seed, j)[0]
            with Evaluator(stage_cfg, threads=threads, start=start) as evaluator:
                start = settled_end(evaluator, np.zeros(evaluator.scene.plan.size), config.stages[j].hand_over)
    return Evaluator(screened(stage_config(config, k), start, config.seed, k)[0], threads=threads, start=start)
