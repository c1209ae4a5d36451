"""Replaying a skeleton's motion exactly from a run directory.

A run directory holds the config used (``config.toml``), the seated start state
(``seated_state.npy``) and every skeleton's forces (``result.json``, read as a
``skelevo.record.RunRecord``). The simulation is
deterministic and independent of batch and thread, so simulating the same forces from
the same state gives the same motion, bit for bit (same MuJoCo version and machine).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skelevo import rundir
from skelevo.config import Config
from skelevo.errors import ConfigError
from skelevo.evaluator import Evaluator, KeptMotion, evaluate
from skelevo.fitness import Goal
from skelevo.model import BuiltModel
from skelevo.record import IterationRecord, RunRecord
from skelevo.rundir import stored_config
from skelevo.simulation import Scene


@dataclass(frozen=True)
class Motion:
    """A whole motion at the physics timestep.

    qpos: (frames x nq): the scripted lying-to-seated motion, then the evolved rise
    until settled. rise_start: index of the first frame of the rise. timestep: s.
    """

    qpos: np.ndarray
    rise_start: int
    timestep: float
    forces: np.ndarray
    fitness: float
    standing: bool


def run_config(run_dir: Path) -> Config:
    """Returns the config a run used, with the skeleton file stored beside it (the
    skeleton as it was when the run was made)."""
    config = stored_config(run_dir)
    if (Path(run_dir) / "skeleton.toml").is_file():
        config = config.model_copy(update={"skeleton": str(Path(run_dir) / "skeleton.toml")})
    return config


def open_run(run_dir: Path, threads: int | None = 1, stage: int | None = None) -> tuple[RunRecord, Evaluator]:
    """Returns the record of a finished run and an evaluator of its config and skeleton
    (threads: None for the config's), checked to start from the run's stored seated
    state. For a staged run, the evaluator is stage ``stage``'s (0-based; default the last
    stage run), checked to start from the stored start of that stage (its iterations:
    ``RunRecord.history_of(stage)``). The caller closes the evaluator."""
    run_dir = Path(run_dir)
    result = RunRecord.load(run_dir)
    config = run_config(run_dir)
    start = None
    k = result.stage_index(stage)
    if k is not None:
        from skelevo.stages import chained_starts, ran_config

        start = chained_starts(config, result.stages[: k + 1], run_dir, threads)[k]
        config = ran_config(config, k, result.stages[k])
    evaluator = Evaluator(config, threads=threads, start=start)
    if start is None:
        try:
            seated = evaluator.scene.seated_state
            rundir.check_stored_state(run_dir / "seated_state.npy", seated, "the seated state", "cannot replay")
            if evaluator.scene.found_start is not None:
                rundir.check_found_start(run_dir, evaluator.scene.found_start, "cannot replay")
        except ConfigError:
            evaluator.close()
            raise
    return result, evaluator


def _run_forces(run_dir: Path, forces: np.ndarray, size: int) -> np.ndarray:
    if forces.shape != (size,):
        n = forces.shape[-1] if forces.ndim else 0
        raise ConfigError(f"{run_dir}: result.json has {n} forces per skeleton, the config {size} active bones")
    return forces


@dataclass(frozen=True)
class Replayed:
    """Motions replayed from a run directory, with the scene and goal they ran in."""

    motions: list[Motion]
    scene: Scene
    goal: Goal


def replay_members(
    run_dir: Path, members: Sequence[int | None], iteration: int | None = None, stage: int | None = None
) -> Replayed:
    """Returns the motions of some members (1-based; None: the best) at an iteration
    (1-based; default the last) of a finished run (of a staged run: of stage ``stage``,
    0-based, default the last run), simulated in one batch."""
    # iteration None stays None: the record's best is then the polished best, if polished
    return replay_pairs(run_dir, [(iteration, number) for number in members], stage=stage)


def replay_pairs(
    run_dir: Path,
    pairs: Sequence[tuple[int | None, int | None]],
    threads: int | None = 1,
    stage: int | None = None,
    simulations: RunSimulations | None = None,
) -> Replayed:
    """Returns the motions of (iteration, member) pairs of a finished run (both 1-based;
    iteration None: the last; member None: that iteration's best (both None: the run's
    best, after polish the polished best); of a staged run: of stage ``stage``, 0-based,
    default the last run), simulated in one batch, each distinct genome once (an elite
    is the same genome at every iteration it survives), on threads native threads (None:
    the run config's); or taken from simulations of the whole run, simulating nothing."""
    run_dir = Path(run_dir)
    record = RunRecord.load(run_dir)
    chosen = [record.member(number, iteration, stage) for iteration, number in pairs]  # bad numbers fail first
    if simulations is not None:
        run = simulations.of(stage)
        scene, goal = run.scene, run.goal
        js = [run.genome(member.forces) for member in chosen]
        distinct, of_member = run.forces, np.array(js, dtype=int)
        qpos, psi, standing = run.qpos, run.psi, run.standing
    else:
        _, evaluator = open_run(run_dir, threads, stage)
        with evaluator:
            scene, goal = evaluator.scene, evaluator.goal
            forces = np.array([_run_forces(run_dir, member.forces, scene.plan.size) for member in chosen])
            distinct, of_member = np.unique(forces, axis=0, return_inverse=True)
            fitness, outcome = evaluate(evaluator.simulator, goal, distinct, keep_trajectory=True)
        qpos = [t[:, 1 : 1 + scene.model.nq] for t in outcome.trajectory]
        psi, standing = fitness.psi, fitness.standing
    motions = {}
    for j in dict.fromkeys(of_member.ravel().tolist()):
        motions[j] = Motion(
            qpos=_until_finite(np.vstack([scene.script, qpos[j]])),
            rise_start=len(scene.script),
            timestep=scene.timestep,
            forces=distinct[j],
            fitness=float(psi[j]),
            standing=bool(standing[j]),
        )
    return Replayed([motions[j] for j in of_member.ravel()], scene, goal)


def _until_finite(qpos: np.ndarray) -> np.ndarray:
    """Returns the rows of qpos (frames x nq) before the first non-finite one: a diverged
    body until it blew up (the exports cannot hold NaN)."""
    finite = np.isfinite(qpos).all(axis=1)
    return qpos if finite.all() else qpos[: int(np.argmin(finite))]


def replay(run_dir: Path, member: int | None = None, iteration: int | None = None) -> Motion:
    """Returns the motion of one member (1-based; default the best) at an iteration
    (1-based; default the last) of a finished run. Of a staged run with neither given:
    the whole motion, every stage's best in sequence (``staged_motion``)."""
    if member is None and iteration is None and RunRecord.load(Path(run_dir)).stages:
        return staged_motion(run_dir)[0]
    return replay_members(run_dir, [member], iteration).motions[0]


def staged_motion(run_dir: Path, simulations: RunSimulations | None = None) -> tuple[Motion, BuiltModel]:
    """Returns the whole motion of a staged run: the best skeleton of each stage's last
    iteration, from that stage's start until it settled, stage after stage (each stage
    starts where the one before ended), (frames x nq) at the physics timestep; and the
    built model of its first stage. simulations: the run's, to take the motions from."""
    from skelevo.stages import rested_rows

    stages, config = RunRecord.load(Path(run_dir)).stages, stored_config(run_dir)
    replays = [replay_pairs(run_dir, [(None, None)], stage=k, simulations=simulations) for k in range(len(stages))]
    motions = [replayed.motions[0] for replayed in replays]
    # Each stage's motion until its hand-over (StageConfig.hand_over), the last one's whole.
    shown = [
        m.qpos[: len(m.qpos) - (rested_rows(r.scene, config.stages[k].hand_over) if k + 1 < len(motions) else 0)]
        for k, (m, r) in enumerate(zip(motions, replays, strict=True))
    ]
    return Motion(
        qpos=np.vstack(shown),
        rise_start=motions[0].rise_start,
        timestep=motions[0].timestep,
        forces=np.concatenate([m.forces for m in motions]),
        fitness=motions[-1].fitness,
        standing=motions[-1].standing,
    ), replays[0].scene.built


def frames_at(motion: Motion, fps: float) -> np.ndarray:
    """Returns the motion's qpos at t = k / fps (k = 0, 1, ... up to its end), each from
    the nearest physics step (at most half a step off), (frames x nq)."""
    duration = (len(motion.qpos) - 1) * motion.timestep
    times = np.arange(int(np.floor(duration * fps + 1e-9)) + 1) / fps
    steps = np.minimum(np.rint(times / motion.timestep).astype(int), len(motion.qpos) - 1)
    return motion.qpos[steps]


@dataclass(frozen=True)
class RunMotions:
    """Every skeleton's rise at every iteration of a run, sampled at ``fps`` (frames/s).

    motions: one (frames x nq) qpos array per distinct genome of the run: the seated
    start, the rise until the skeleton came to rest, then its final pose as last frame.
    motion_of: (iterations x population) index into motions of each skeleton (0-based).
    history: the run's iterations (indices 0-based, see ``skelevo.record``).
    """

    history: tuple[IterationRecord, ...]
    scene: Scene
    goal: Goal
    fps: float
    motions: list[np.ndarray]
    motion_of: np.ndarray


@dataclass(frozen=True)
class SimulatedRun:
    """Each distinct genome of a run (of one stage) simulated once, at the physics timestep.

    forces: (genomes x active bones) N·s, in the order the history first has them.
    qpos: per genome, (steps x nq) the rise after the start state (row i: time (i + 1) * h).
    settled, psi (m), standing: per genome, as the simulation ended (psi checked against
    result.json). motion_of: (iterations x population) index into them of each skeleton.
    """

    history: tuple[IterationRecord, ...]
    scene: Scene
    goal: Goal
    forces: np.ndarray
    qpos: list[np.ndarray]
    settled: np.ndarray
    psi: np.ndarray
    standing: np.ndarray
    motion_of: np.ndarray

    def genome(self, forces: np.ndarray) -> int:
        """Returns the index of a genome of the run (active bones,) N·s."""
        same = np.flatnonzero((self.forces == forces).all(axis=1))
        if not len(same):
            raise ValueError("not a genome of this run")  # a caller's mistake: every member's genome is simulated
        return int(same[0])


def simulate_run(
    run_dir: Path,
    threads: int | None = None,
    batch: int = 16,
    stage: int | None = None,
    kept: dict[bytes, KeptMotion] | None = None,
) -> SimulatedRun:
    """Returns every distinct genome of a whole run (of a staged run: of one stage,
    0-based, default the last run) simulated once (elites repeat across iterations), on
    threads native threads (None: the run config's); checks that each has the fitness the
    run recorded. kept: motions the run's own evaluations kept (``Evaluator.keep_motions``,
    genome bytes -> motion), taken instead of simulating those genomes again."""
    kept = kept or {}
    run_dir = Path(run_dir)
    result, evaluator = open_run(run_dir, threads, stage)
    with evaluator:
        scene = evaluator.scene
        distinct: dict[bytes, int] = {}
        genomes: list[np.ndarray] = []
        recorded: list[float] = []
        motion_of = []
        history = result.history_of(stage)
        for row in history:
            indices = []
            for member in row.members:
                forces = _run_forces(run_dir, member.forces, scene.plan.size)
                if forces.tobytes() not in distinct:
                    distinct[forces.tobytes()] = len(genomes)
                    genomes.append(forces)
                    recorded.append(member.fitness)
                indices.append(distinct[forces.tobytes()])
            motion_of.append(indices)
        motions: dict[int, KeptMotion] = {j: kept[g.tobytes()] for j, g in enumerate(genomes) if g.tobytes() in kept}
        missing = [j for j in range(len(genomes)) if j not in motions]
        nq = scene.model.nq
        for start in range(0, len(missing), batch):
            chunk = missing[start : start + batch]
            forces = np.array([genomes[j] for j in chunk])
            fitness, outcome = evaluate(evaluator.simulator, evaluator.goal, forces, keep_trajectory=True)
            for k, j in enumerate(chunk):
                motions[j] = KeptMotion.of(fitness, outcome, k, nq)
        ordered = [motions[j] for j in range(len(genomes))]
        if any(m.psi != psi for m, psi in zip(ordered, recorded, strict=True)):
            raise ConfigError(f"{run_dir}: replayed fitness differs from result.json (another MuJoCo or machine?)")
    return SimulatedRun(
        history,
        scene,
        evaluator.goal,
        np.array(genomes),
        [m.qpos for m in ordered],
        np.array([m.settled for m in ordered], dtype=bool),
        np.array([m.psi for m in ordered]),
        np.array([m.standing for m in ordered], dtype=bool),
        np.array(motion_of),
    )


class RunSimulations:
    """The simulations of a run directory, each stage's done once when first asked for:
    what the video (``replay_run``) and the 3D view's population glbs (``replay_pairs``)
    of one ``skelevo run`` share, rather than simulating the run twice."""

    def __init__(
        self, run_dir: Path, threads: int | None = None, kept: dict[int | None, dict[bytes, KeptMotion]] | None = None
    ):
        """threads: native threads of the simulations (None: the run config's). kept: the
        motions the evolution kept (``Evaluator.keep_motions``), by stage (0-based; None for
        a run without stages), so that only the genomes it did not keep (those of a resumed
        run's earlier iterations, a Ray run's) are simulated."""
        self.run_dir, self.threads, self.kept = Path(run_dir), threads, kept or {}
        self._runs: dict[int | None, SimulatedRun] = {}

    def of(self, stage: int | None = None) -> SimulatedRun:
        """Returns the simulation of the run (of a staged run: of stage ``stage``, 0-based,
        default the last run)."""
        record = RunRecord.load(self.run_dir)
        k = record.stage_index(stage)
        if k not in self._runs:
            self._runs[k] = simulate_run(self.run_dir, self.threads, stage=k, kept=self.kept.get(k))
        return self._runs[k]


def replay_run(
    run_dir: Path,
    fps: float,
    threads: int | None = None,
    batch: int = 16,
    stage: int | None = None,
    simulations: RunSimulations | None = None,
) -> RunMotions:
    """Returns the motions of a whole run (of a staged run: of one stage, 0-based, default
    the last run), simulating each distinct genome once (elites repeat across iterations)
    or taking them from simulations; checks that each replay has the fitness the run recorded."""
    if simulations is not None:
        run = simulations.of(stage)
    else:
        run = simulate_run(run_dir, threads, batch, stage)
    motions = [_rise_frames(run.scene, q, bool(s), fps) for q, s in zip(run.qpos, run.settled, strict=True)]
    return RunMotions(run.history, run.scene, run.goal, fps, motions, run.motion_of)


def _rise_frames(scene: Scene, rise: np.ndarray, settled: bool, fps: float) -> np.ndarray:
    """Returns qpos at fps from the seated state until the body came to rest (the start of
    its last physics.static_time when settled), then the final qpos. (frames x nq); rise:
    (steps x nq) the qpos after the seated state."""
    nq, h = scene.model.nq, scene.timestep
    qpos = np.vstack([scene.seated_state[1 : 1 + nq], rise])  # row i: time i * h
    qpos = _until_finite(qpos)
    still = int(np.ceil(scene.config.physics.static_time / h)) if settled else 1
    rest = max(0, len(qpos) - still)
    steps = np.minimum(np.round(clip_times(rest * h, fps) / h).astype(int), len(qpos) - 1)
    return np.vstack([qpos[steps], qpos[-1:]])


# A video's iteration plays in real time for its first REAL_TIME_S, then TIME_LAPSE times
# faster until its slowest skeleton rests: the rises, throws and falls happen in the first
# seconds, and what follows is bodies creeping to rest, which set the clip's length (one
# slow skeleton held a floor-sit crouch iteration for 20 s). docs/benchmarks.md, "floor-sit as
# the default (stop 21): the video of a staged run".
REAL_TIME_S = 5.0
TIME_LAPSE = 4


def clip_times(duration: float, fps: float) -> np.ndarray:
    """Returns the times (s) of a video clip's frames over a motion of ``duration`` s:
    every 1/fps s up to REAL_TIME_S, then every TIME_LAPSE/fps s (frames from
    ``time_lapse_from(fps)`` on)."""
    real = np.arange(0.0, min(duration, REAL_TIME_S) + 1e-9, 1.0 / fps)
    if duration <= REAL_TIME_S:
        return real
    fast = np.arange(real[-1] + TIME_LAPSE / fps, duration + 1e-9, TIME_LAPSE / fps)
    return np.concatenate([real, fast])


def time_lapse_from(fps: float) -> int:
    """Returns the first frame (0-based) of a clip that plays TIME_LAPSE times faster."""
    return int(np.floor(REAL_TIME_S * fps + 1e-9)) + 1
