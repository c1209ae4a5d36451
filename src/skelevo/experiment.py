"""The application layer: a whole run's lifecycle, for the CLI, ``bench`` and notebooks.

``run(config)`` chooses or resumes the run directory, screens the bones (when the config
says ``active_bones = "auto"``), evolves with a checkpoint after every iteration (a staged
task: stage by stage, ``skelevo.stages``), writes ``result.json``, then the exports, the
video and the report, and returns a ``Run``: the directory and its typed record
(``skelevo.record.RunRecord``). It prints nothing: ``on_iteration`` gets each row of the
iteration table, ``on_message`` each line of progress (of a staged task, the line opening
each stage too), ``on_warning`` each thing that went wrong without costing the run (no
OpenGL for the video, a failed export), which the returned run also lists.

Errors a person can cause are ``ConfigError``s that name the argument they are about
(``field``); the CLI spells it as its flag. Ctrl-C or SIGTERM during the evolution
raises ``RunInterrupted`` once the last iteration is saved.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from skelevo.config import Config, with_overrides
from skelevo.config import load_config as _load_config
from skelevo.errors import ConfigError
from skelevo.record import IterationRecord, Member, RunRecord

if TYPE_CHECKING:  # heavy (MuJoCo): imported when used
    from skelevo.evaluator import Backend
    from skelevo.evolution import EvolutionResult
    from skelevo.exports import Export
    from skelevo.fitness import Fitness
    from skelevo.motion import Motion, RunSimulations
    from skelevo.optimizers import Optimizer

# Polish's weighted measures (skelevo.polish), as result.json names them.
_POLISHED_MEASURES = {"foot_slide": "foot_slide_m", "jitter": "jitter_rad_s2"}
BONE_SCREEN = "bone_screen.json"  # what the bone screen chose and spent, in the run directory
_SECTIONS = ("physics", "poses", "tone", "forces", "fitness", "scene", "evolution")

Say = Callable[[str], None]


def _quiet(text: str) -> None:
    """Drops a message: a library says nothing unless asked."""


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped a run; ``iteration`` (0: none) is saved in ``directory``
    and ``run(resume=directory)`` continues it."""

    def __init__(self, directory: Path, iteration: int):
        super().__init__(f"interrupted; iteration {iteration} is saved in {directory}")
        self.directory, self.iteration = directory, iteration


# --- config ----------------------------------------------------------------------------


def load_config(
    path: str | Path | None = None, *, task: str | None = None, skeleton: str | None = None, **overrides
) -> Config:
    """Returns the config of a TOML file (None: the paper's experiment) with a task and a
    skeleton (shipped names or files) and ``overrides`` applied on top.

    overrides: top-level keys (``seed=3``, ``threads=1``), whole sections as dicts
    (``evolution={"sigma": 0.2}``), or a key of one section by its own name when no other
    section has it (``max_iterations=2``, ``optimizer="cma"``, ``active_bones="auto"``).
    Raises ConfigError naming the file and key, or the argument.
    """
    config = _load_config(path, task=task, skeleton=skeleton)
    return with_overrides(config, _nested(overrides), "arguments") if overrides else config


def _nested(overrides: dict) -> dict:
    """Returns the overrides as a partial config document (sections as dicts)."""
    owners: dict[str, list[str]] = {}
    for section in _SECTIONS:
        for key in type(getattr(Config(), section)).model_fields:
            owners.setdefault(key, []).append(section)
    document: dict = {}
    for key, value in overrides.items():
        if key in _SECTIONS and isinstance(value, dict):  # beside keys of it given by name
            document[key] = {**document.get(key, {}), **value}
        elif key in Config.model_fields:
            document[key] = value
        elif len(owners.get(key, ())) == 1:
            document.setdefault(owners[key][0], {})[key] = value
        elif key in owners:
            raise ConfigError(f"is a key of {' and '.join(owners[key])}; give it in its section's dict", field=key)
        else:
            raise ConfigError("is not a config key", field=key)
    return document


def _resolve(config: Config | str | Path | None) -> tuple[Config, str]:
    """Returns the config and how errors found while building its scene name it."""
    if isinstance(config, Config):
        return config, "config"
    if config is None:
        return _load_config(), "default config"
    return _load_config(config), str(config)


def screen_bones(config: Config, on_message: Say = _quiet) -> tuple[Config, dict | None]:
    """Returns the config with its active bones chosen by the sensitivity screen when it
    says ``active_bones = "auto"`` (``skelevo.bone_screen``), and the screen's record
    (None when the config lists its bones)."""
    from skelevo.bone_screen import screen

    config, record = screen(config, np.random.default_rng([config.seed, 1]))
    if record is not None:
        on_message(f"bone screen: {record['evaluations']} evaluations chose active bones {config.forces.active_bones}")
    return config, record


def open_evaluator(config: Config, source: str = "config", backend: str = "threads", **options) -> Backend:
    """Returns the evaluator of ``backend`` (options: address, workers, batch_size for
    Ray), naming ``source`` in errors found while building the scene (unknown bones or
    joints, poses outside joint ranges)."""
    from skelevo.backends import BackendError
    from skelevo.backends import open_evaluator as open_backend

    try:
        return open_backend(config, backend, **options)
    except BackendError:
        raise
    except ConfigError as exc:
        if exc.located:
            raise
        raise ConfigError(f"{source}: {exc}") from None


# --- evolution -------------------------------------------------------------------------


def make_optimizer(evaluator: Backend, config: Config) -> Optimizer:
    """Returns the config's optimizer over the evaluator's plan, seeded by the config."""
    from skelevo.optimizers import make_optimizer as make

    return make(evaluator.scene.plan, config.evolution, np.random.default_rng(config.seed))


def evolve(
    evaluator: Backend,
    config: Config,
    optimizer: Optimizer | None = None,
    resume: EvolutionResult | None = None,
    on_step: Callable[[EvolutionResult], None] | None = None,
) -> EvolutionResult:
    """Returns the evolution of ``config`` over ``evaluator`` until its optimizer (by
    default the config's, seeded by it) is done. resume: the run so far, replayed into
    ``optimizer`` (``skelevo.evolution.replay``). on_step(the run so far) after each new
    iteration."""
    from skelevo.evolution import evolve as loop

    optimizer = optimizer or make_optimizer(evaluator, config)
    callback = None if on_step is None else (lambda row, so_far: on_step(so_far))
    return loop(evaluator, optimizer, on_iteration=callback, resume=resume)


# --- a run -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """A finished run: its directory and what it recorded; ``warnings``: what went wrong
    without costing the run (empty for a run loaded from disk)."""

    directory: Path
    record: RunRecord
    warnings: tuple[str, ...] = field(default=())

    @classmethod
    def load(cls, directory: str | Path) -> Run:
        """Returns the run in a finished run directory."""
        return cls(Path(directory), RunRecord.load(directory))

    @property
    def success(self) -> bool:
        """Returns whether every member stands at the last iteration."""
        return self.record.success

    @property
    def iterations(self) -> int:
        return self.record.iterations

    @property
    def evaluations(self) -> int:
        return self.record.evaluations

    @property
    def history(self) -> tuple[IterationRecord, ...]:
        return self.record.history

    @property
    def best(self) -> Member:
        """Returns the best member of the last iteration."""
        return self.record.best

    def replay(self, member: int | None = None, iteration: int | None = None) -> Motion:
        """Returns a member's whole motion (1-based; default the best of the last iteration)."""
        return replay(self.directory, member=member, iteration=iteration)

    def export(self, member: int | None = None, iteration: int | None = None, **options) -> Export:
        """Writes a member's motion as best.bvh and best.glb (see ``skelevo.exports``)."""
        return export(self.directory, member=member, iteration=iteration, **options)


def default_directory(config: Config) -> Path:
    """Returns where a run goes when no directory is given: runs/<date>-<time>-seed<N>."""
    return Path("runs") / f"{datetime.now():%Y%m%d-%H%M%S}-seed{config.seed}"


def run(
    config: Config | str | Path | None = None,
    *,
    out: str | Path | None = None,
    resume: str | Path | None = None,
    force: bool = False,
    threads: int | None = None,
    render: bool = True,
    export: bool = True,
    backend: str = "threads",
    address: str | None = None,
    workers: int | None = None,
    batch_size: int | None = None,
    max_iterations: int | None = None,
    on_iteration: Callable[[IterationRecord], None] | None = None,
    on_message: Say | None = None,
    on_warning: Say | None = None,
    progress: TextIO | None = None,
    source: str | None = None,
) -> Run:
    """Runs an experiment to its end and returns the run.

    config: a Config, a TOML file, or None for the paper's experiment. out: the run
    directory (default runs/<date>-<time>-seed<N>): new, empty, or a run of the same
    config, which is resumed; anything else is refused unless ``force`` (start afresh
    there). resume: the directory of an interrupted run to continue with its own config
    (then no config, out or force). threads: native threads (0: one per core; default
    the config's). render: the video and film strip (the plot and report are always
    written). export: best.bvh and best.glb. backend: "threads" or "ray" (with address,
    workers, batch_size). max_iterations: the iteration limit (the config's when None);
    with resume, a run that ran out of iterations goes on to this many (``rundir.go_on``:
    more than it had; as one run with this limit). on_iteration: each row of the iteration table, those replayed
    from a checkpoint included. on_message, on_warning: lines of progress and of what
    went wrong without costing the run. progress: where the video's progress bar goes
    (default: nowhere). source: how scene errors name the config
    (default: its file).
    """
    from skelevo import rundir

    say, warn, warnings = on_message or _quiet, on_warning or _quiet, []

    def warning(text: str) -> None:
        warnings.append(text)
        warn(text)

    if resume is not None:
        chosen = {"config": config is not None, "out": out is not None, "force": force}
        given = [name for name, on in chosen.items() if on]
        if given:
            names = ", ".join("{" + name + "}" for name in given)
            raise ConfigError(f"the run keeps its own config; leave out {names}", field="resume", mentions=given)
        directory = Path(resume)
        config, resuming = rundir.stored_config(directory, threads), True
        if max_iterations is not None:
            config = rundir.go_on(directory, config, max_iterations)
        source = source or str(directory / "config.toml")
        screen = None
    else:
        config, default_source = _resolve(config)
        source = source or default_source
        if max_iterations is not None:
            config = with_overrides(config, {"evolution": {"max_iterations": max_iterations}}, "max_iterations")
        if threads is not None:
            config = with_overrides(config, {"threads": threads}, "threads")
        # A staged task screens each stage's bones at the stage's own start (skelevo.stages).
        config, screen = (config, None) if config.stages else screen_bones(config, say)
        directory = Path(out) if out is not None else default_directory(config)
        resuming = rundir.choose(directory, config, force)
    options = {"address": address, "workers": workers, "batch_size": batch_size}
    if config.stages:
        kept = _evolve_stages_in(directory, config, resuming, source, backend, options, say, on_iteration)
    else:
        kept = _evolve_in(directory, config, resuming, screen, source, backend, options, say, on_iteration)
    done = RunRecord.load(directory)
    from skelevo.motion import RunSimulations

    # The exports, the video and the report's 3D view (its population glbs) share one
    # simulation of the run: the motions the evolution kept, and any it did not.
    simulations = RunSimulations(directory, config.threads, kept=kept)
    if export:
        _export_best(directory, warning, simulations)
    say(f"{_verdict(done)}; wrote {directory / 'result.json'}")
    if render:
        from skelevo.render import FPS, WIDTH, NoOpenGL

        try:
            render_video(
                directory, width=WIDTH, fps=FPS, threads=config.threads, on_message=say, progress=progress,
                simulations=simulations,
            )  # fmt: skip
        except NoOpenGL as exc:
            warning(f"no video or film strip: {exc}")
        except Exception as exc:  # the run is written: a failed video must not cost it
            warning(f"warning: the video failed ({exc}); `skelevo render {directory}` retries")
    write_report(directory, on_message=say, simulations=simulations)
    return Run(directory, done, tuple(warnings))


def _evolve_in(
    out: Path,
    config: Config,
    resuming: bool,
    screen: dict | None,
    source: str,
    backend: str,
    options: dict,
    say: Say,
    on_iteration: Callable[[IterationRecord], None] | None,
) -> dict:
    """Evolves in the run directory, checkpointing each iteration, and writes
    result.json. Returns the motions of the genomes it simulated (``Evaluator.keep_motions``),
    as {None: motions}; {} from a backend that keeps none, Ray's."""
    from skelevo import rundir
    from skelevo.checkpoint import CHECKPOINT, load_checkpoint, save_checkpoint, saved_iteration
    from skelevo.evaluator import Evaluator
    from skelevo.evolution import replay
    from skelevo.polish import polish_line, polish_run
    from skelevo.results import iteration_record, jsonable, machine_info, result_record, resumed_timings, write_json

    started = time.perf_counter()

    def tell(rows) -> None:  # the rows as result.json will hold them
        if on_iteration is not None:
            for row in rows:
                on_iteration(IterationRecord.from_json(jsonable(iteration_record(row))))

    with rundir.interrupts_as_keyboard_interrupt(), open_evaluator(config, source, backend, **options) as evaluator:
        scene = evaluator.scene  # bad bones or poses fail above, before any file
        described = evaluator.describe()
        keeping = isinstance(evaluator, Evaluator)  # Ray's evaluators keep no motions
        if keeping:
            evaluator.keep_motions()
        optimizer = make_optimizer(evaluator, config)
        checkpoint = load_checkpoint(out, config, optimizer.name, scene.plan.size) if resuming else None
        rundir.make_dir(out)
        rundir.start(out, config, scene.seated_state, resuming, scene.found_start)
        if screen:
            write_json(out / BONE_SCREEN, screen)
        elif (out / BONE_SCREEN).is_file():  # a resumed run whose bones were screened when it started
            screen = json.loads((out / BONE_SCREEN).read_text())
        earlier = checkpoint.timings if checkpoint else None

        def timings() -> dict:
            return resumed_timings(earlier, started, evaluator)

        def on_step(so_far: EvolutionResult) -> None:
            save_checkpoint(out, config, optimizer, so_far, timings())
            tell(so_far.history[-1:])

        say(
            f"{config.evolution.population} skeletons, seed {config.seed}, "
            f"active bones {list(scene.plan.bones)}, run directory {out}"
        )
        try:
            so_far = replay(optimizer, checkpoint.steps if checkpoint else ())
            if checkpoint:
                checkpoint.check_replay(optimizer, so_far)
                say(f"resuming after iteration {so_far.iterations} ({out / CHECKPOINT})")
                tell(so_far.history)
            result = evolve(evaluator, config, optimizer, so_far, on_step)
            if keeping:
                evaluator.keep_motions(False)  # the polish's genomes are no member of the iterations
            polished = None
            if config.evolution.polish and result.success:
                polished = polish_run(evaluator, scene.plan, config, result)
                say(polish_line(result, polished))
        except KeyboardInterrupt:
            raise RunInterrupted(out, saved_iteration(out)) from None
    record = result_record(
        config,
        scene.plan,
        result,
        {
            "optimizer": optimizer.name,
            **({"bone_screen": screen} if screen else {}),
            "timings": timings(),
            "machine": {**machine_info(), **described},
            "replay": {
                "config": "config.toml",
                "skeleton": "skeleton.toml",
                "seated_state": "seated_state.npy",
                **({"start_pose": "start_pose.json"} if scene.found_start is not None else {}),
                "note": "any skeleton's motion is the simulation of its forces_Ns from seated_state with "
                "config.toml and skeleton.toml: `skelevo replay RUN_DIR --out motion.npz`",
            },
        },
    )
    if polished is not None:
        _add_polish(record, polished, scene, config.threads)
    _add_realism(record, scene, result, config.threads)
    write_json(out / "result.json", record)
    return {None: evaluator.motions} if keeping else {}


def _add_polish(record: dict, polished, scene, threads: int) -> None:
    """Records what polish changed in result.json: ``polish`` (the best and median
    impulse before and after, per iteration the members replaced (1-based), the polished
    population), and ``best`` becomes the polished best, the motion the run exports;
    ``polish.before.best`` keeps the one evolution found, with its realism measures."""
    from skelevo.realism import measure_population

    first = dict(record["best"])
    [measures] = measure_population(scene, np.array([first["forces_Ns"]], dtype=float), threads)
    first["realism"] = None if measures is None else measures.to_json()
    before = [member["total_impulse_body_weight_s"] for member in record["history"][-1]["skeletons"]]
    record["polish"] = {
        "iterations": len(polished.steps),
        "evaluations": polished.evaluations,
        "before": {"best": first, "median_impulse_bw": float(np.median(before))},
        "after": {
            "best_impulse_bw": float(polished.impulse[polished.best]),
            "median_impulse_bw": float(np.median(polished.impulse)),
        },
        "history": [
            {
                "iteration": step.iteration,
                "evaluations": step.evaluations,
                "replaced": [i + 1 for i in step.replaced],
                "impulse_bw": step.impulse.tolist(),
            }  # fmt: skip
            for step in polished.steps
        ],
        "best": polished.best + 1,
        "population": [
            {
                "index": i + 1,
                "forces_Ns": genome.tolist(),
                "impulse_bw": float(impulse),
                **{_POLISHED_MEASURES[k]: float(v[i]) for k, v in polished.measured.items()},
            }
            for i, (genome, impulse) in enumerate(zip(polished.population, polished.impulse, strict=True))
        ],
    }
    record["best"] = {
        "index": polished.best + 1,
        "forces_Ns": polished.population[polished.best].tolist(),
        "fitness": 0.0,
        "standing": True,
        "polished": True,
    }


def _verdict(done: RunRecord) -> str:
    """Returns how a finished run went, in one line."""
    diverged = f", {done.diverged_evaluations} diverged" if done.diverged_evaluations else ""
    spent = f"{done.evaluations} evaluations{diverged}, {done.timings['wall_s']:.1f} s"
    if done.stages:
        went = ", ".join(f"{s.name} {'ok' if s.success else 'FAILED'} in {s.iterations}" for s in done.stages)
        verdict = "every stage succeeded" if done.success else f"stage {done.failed_stage} failed"
        return f"{verdict} ({went}; {spent})"
    verdict = "every skeleton stands" if done.success else f"{done.standing_at_end} of {done.population} stand"
    return f"{verdict} after {done.iterations} iterations, {spent}"


def _evolve_stages_in(
    out: Path,
    config: Config,
    resuming: bool,
    source: str,
    backend: str,
    options: dict,
    say: Say,
    on_iteration: Callable[[IterationRecord], None] | None,
) -> dict:
    """Runs a staged config's stages in the run directory (``skelevo.stages``: each stage
    checkpointed after every iteration, on ``backend``) and writes result.json. Returns
    the motions each stage's evaluations kept, by stage (0-based; none from Ray)."""
    from contextlib import nullcontext

    from skelevo import rundir
    from skelevo.backends import check_options
    from skelevo.results import iteration_record, jsonable, machine_info, write_json
    from skelevo.stages import check_stages, run_stages, saved_stage, staged_record

    check_stages(config)  # bad key poses and backend options fail here, before any file
    check_options(backend, **options)  # the directory is made once stage 1's scene is built

    def tell(row) -> None:  # the row as result.json will hold it
        if on_iteration is not None:
            on_iteration(IterationRecord.from_json(jsonable(iteration_record(row))))

    def open_stage(stage_cfg: Config, start):
        return open_evaluator(stage_cfg, source, backend, start=start, **options)

    say(
        f"{config.evolution.population} skeletons, seed {config.seed}, {len(config.stages)} stages, run directory {out}"
    )
    if backend == "ray":  # one cluster for every stage, not one each
        from skelevo.backends.ray import connection

        cluster = connection(options.get("address"), options.get("workers"))
    else:
        cluster = nullcontext()
    with rundir.interrupts_as_keyboard_interrupt(), cluster:
        try:
            runs = run_stages(config, out, resuming, on_row=tell, on_message=say, open_backend=open_stage, keep=True)
        except KeyboardInterrupt:
            raise RunInterrupted(out, saved_stage(out)[1]) from None
    machine = {**machine_info(), "backend": backend, **{k: v for k, v in options.items() if v is not None}}
    record = staged_record(config, runs, {"optimizer": config.evolution.optimizer, "machine": machine})
    last = runs[-1]
    if last.polished is not None:
        _add_polish(record, last.polished, last.scene, config.threads)
    _add_realism(record, last.scene, last.result, config.threads)  # the last stage's best
    if record["success"]:  # and the whole get-up, every stage's best in sequence
        from skelevo.realism import measure_getup
        from skelevo.stages import handed_over

        getup = measure_getup(handed_over(runs))
        record["best"]["getup"] = None if getup is None else getup.to_json()
    write_json(out / "result.json", record)
    return {k: run.kept for k, run in enumerate(runs) if run.kept is not None}


def _add_realism(record: dict, scene, result: EvolutionResult, threads: int) -> None:
    """Adds the realism measures (skelevo.realism) of the best member of the last
    iteration, the motion the run exports, to result.json's ``best``. (Every member's
    would cost a second simulation of the population: ``skelevo bench realism``.)"""
    from skelevo.realism import measure_population

    [measures] = measure_population(scene, np.array([record["best"]["forces_Ns"]], dtype=float), threads)
    record["best"]["realism"] = None if measures is None else measures.to_json()


def _export_best(directory: Path, warning: Say, simulations) -> None:
    """Writes best.bvh and best.glb (the motion from simulations, ``motion.RunSimulations``);
    a failure costs the run nothing but a warning."""
    from skelevo.exports import export_motion

    try:
        export_motion(directory, simulations=simulations)
    except Exception as exc:  # the run's results are written; the export is a convenience
        warning(f"warning: export of the best motion failed ({type(exc).__name__}: {exc})")


class _Discard:
    """A text stream that keeps nothing: the library prints no progress unless asked."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def render_video(
    directory: str | Path, *, width: int | None = None, fps: float | None = None, threads: int | None = None,
    on_message: Say = _quiet, progress: TextIO | None = None, simulations: RunSimulations | None = None,
) -> None:  # fmt: skip
    """Writes run.mp4 and filmstrip.png of a finished run (``skelevo.render``); width px
    (default 960), fps frames per second (default 20); progress: a stream for the progress
    bar (default: none); simulations: the run's, to share (``motion.RunSimulations``).
    Raises NoOpenGL without OpenGL."""
    from skelevo.render import FPS, WIDTH, render_run

    directory = Path(directory)
    width, fps = width or WIDTH, fps or FPS
    if not 1.0 <= fps <= 120.0:
        raise ConfigError(f"expected 1..120, found {fps:g}", field="fps")
    if not 64 <= width <= 3840:
        raise ConfigError(f"expected 64..3840 px, found {width}", field="width")
    RunRecord.load(directory)  # a finished run directory, before any work
    rendered = render_run(
        directory, width=width, fps=fps, threads=threads, progress=progress or _Discard(), simulations=simulations
    )
    on_message(
        f"wrote {directory / 'run.mp4'} ({sum(rendered.frames_per_iteration)} frames, "
        f"{rendered.width}x{rendered.height}, {rendered.fps:g} fps) and {directory / 'filmstrip.png'} "
        f"in {rendered.seconds:.1f} s"
    )


def write_report(directory: str | Path, *, on_message: Say = _quiet, simulations: RunSimulations | None = None) -> Path:
    """Writes fitness.png and report.html of a finished run; returns the report's path.
    simulations: the run's, to share with the video (``motion.RunSimulations``)."""
    from skelevo.report import write_fitness_plot
    from skelevo.report import write_report as write

    directory = Path(directory)
    write_fitness_plot(directory)
    page = write(directory, simulations)
    on_message(f"wrote {directory / 'fitness.png'} and {page}")
    return page


# --- what a finished run can give ---------------------------------------------------------


def replay(run_dir: str | Path, member: int | None = None, iteration: int | None = None) -> Motion:
    """Returns the whole motion (lying, seated, rising, standing) of member ``member``
    (1-based, as the iteration table numbers them; default the best) at ``iteration``
    (1-based; default the last), re-simulated exactly from the run directory."""
    from skelevo.motion import replay as replay_member

    return replay_member(Path(run_dir), member, iteration)


def export(
    run_dir: str | Path,
    member: int | None = None,
    iteration: int | None = None,
    fps: int = 30,
    population: bool = False,
) -> Export:
    """Writes one member's motion (1-based; default the best) at ``iteration`` (1-based;
    default the last) as best.bvh and best.glb in the run directory at ``fps`` (1 to
    240), or with ``population`` every member side by side as population-<iteration>.glb."""
    from skelevo.exports import export_motion, export_population

    if population and member is not None:
        raise ConfigError("exports every member; leave out {member}", field="population", mentions=("member",))
    if population:
        return export_population(Path(run_dir), iteration, fps)
    return export_motion(Path(run_dir), member, iteration, fps)


@dataclass(frozen=True)
class Evaluation:
    """Force vectors and what each did: genomes (n x n_active, N·s, in the order of
    ``active_bones``) and their fitness (every array (n,))."""

    genomes: np.ndarray
    fitness: Fitness
    active_bones: tuple[int, ...]

    @property
    def standing(self) -> np.ndarray:
        """Returns whether each vector stands its skeleton up, (n,) bool."""
        return self.fitness.standing


def evaluate(
    config: Config | str | Path | None = None,
    genomes: np.ndarray | None = None,
    *,
    random: int | None = None,
    seed: int = 0,
    threads: int | None = None,
    on_message: Say = _quiet,
) -> Evaluation:
    """Returns the fitness of ``genomes`` (n x n_active, N·s), or with ``random=N`` of the
    zero vector followed by N vectors drawn uniformly from the feasible intervals with
    ``seed`` (as ``skelevo evaluate``)."""
    config, source = _resolve(config)
    if (genomes is None) == (random is None):
        raise ConfigError("give genomes or random=N, one of them", field="genomes")
    if random is not None and random < 1:
        raise ConfigError(f"expected a number >= 1, found {random}", field="random")
    if threads is not None:
        config = with_overrides(config, {"threads": threads}, "threads")
    config, _ = screen_bones(config, on_message)
    with open_evaluator(config, source) as evaluator:
        plan = evaluator.scene.plan
        if random is not None:
            genomes = np.vstack([np.zeros((1, plan.size)), plan.sample(np.random.default_rng(seed), random)])
        genomes = np.asarray(genomes, dtype=float)
        if genomes.ndim != 2 or genomes.shape[1] != plan.size:
            raise ConfigError(f"expected (n x {plan.size}) forces, found shape {genomes.shape}", field="genomes")
        fitness = evaluator(genomes)
    return Evaluation(genomes, fitness, tuple(plan.bones))
