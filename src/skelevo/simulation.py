"""Batched physics: every skeleton of a batch from the seated state to settling.

All skeletons of a batch run in native threads through ``mujoco.rollout`` in chunks of
``physics.chunk_time``; after each chunk those that have been static for
``physics.static_time`` (or have diverged, or reached ``physics.max_time``) drop out, so
no skeleton is simulated longer than it needs. Each skeleton runs in its own MjData:
none can touch or influence another. The chunk grid is fixed, so the outcome of a genome
does not depend on which batch or thread it ran in, and a replay is bit-identical.

Controls per step are [tone targets (nu), xfrc_applied (6 x nbody)]: the tone's targets
move linearly from the seated to the standing pose over ``tone.ramp_time`` from
``forces.tau``; the impulses of Eq. (1) are vertical xfrc forces on their steps (or, with
``forces.spread``, on every step of their burst's span); ``forces.torques`` move their
drives' targets over the burst's span.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property

import mujoco
import mujoco.rollout
import numpy as np

from skelevo.config import Config, PoseConfig
from skelevo.impulses import ImpulsePlan, make_plan
from skelevo.initial_pose import checked_pose, found_start, key_pose, lying_to_seated, make_initial_pose
from skelevo.model import BuiltModel, build_model, seat_under_hips
from skelevo.skeleton import load_skeleton

CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
ON_FLOOR = 0.02  # m: a sole corner this close to the floor is on it (issue 13's foot slide)
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class Scene:
    """Everything fixed for one experiment: model, start state, tone targets, impulses."""

    built: BuiltModel
    plan: ImpulsePlan
    config: Config
    seated_state: np.ndarray  # (nstate,) mjSTATE_FULLPHYSICS, time 0
    seated_ctrl: np.ndarray  # (nu,) tone targets of the seated pose, rad
    standing_ctrl: np.ndarray  # (nu,) tone targets of the standing pose, rad
    via_ctrl: np.ndarray  # (nu,) tone targets of poses.via (used when tone.via_time > 0), rad
    settling: np.ndarray  # (frames x nq) the seated pose settling before time 0
    chained: bool = False  # a stage after the first: it starts where the previous one ended
    found_start: dict | None = None  # the start found for a task's [start] (FoundPose.record()), else None
    key_pose: PoseConfig = PoseConfig()  # poses.standing as angles: the tone's target (a stage's key pose)
    found_key_pose: dict | None = None  # what was found for it when it names a posture, else None

    @cached_property
    def script(self) -> np.ndarray:
        """Returns the motion before time 0: scripted lying-to-seated, then the settling,
        (frames x nq) qpos at the physics timestep; nothing for a chained stage."""
        if self.chained or self.found_start is not None:  # a found start is placed: nothing scripted before
            return self.settling
        return np.vstack([lying_to_seated(self.built, self.config), self.settling])

    @property
    def model(self) -> mujoco.MjModel:
        return self.built.model

    @property
    def timestep(self) -> float:
        return float(self.built.model.opt.timestep)

    def window_controls(self, genomes: np.ndarray, nstep: int) -> np.ndarray:
        """Returns the controls of the first nstep steps, (n x nstep x ncontrol)."""
        model, plan, cfg = self.built.model, self.plan, self.config
        n = len(genomes)
        t = np.arange(nstep) * self.timestep
        start, ramp, via = cfg.tone.ramp_start, cfg.tone.ramp_time, cfg.tone.via_time
        if via > 0:  # two phases: start pose -> via pose -> standing
            first = np.clip((t - start) / via, 0.0, 1.0)
            second = np.clip((t - start - via) / ramp, 0.0, 1.0) if ramp > 0 else (t >= start + via) * 1.0
            ctrl = (
                self.seated_ctrl
                + first[:, None] * (self.via_ctrl - self.seated_ctrl)
                + second[:, None] * (self.standing_ctrl - self.via_ctrl)
            )
        else:
            progress = np.clip((t - start) / ramp, 0.0, 1.0) if ramp > 0 else (t >= start) * 1.0
            ctrl = self.seated_ctrl + progress[:, None] * (self.standing_ctrl - self.seated_ctrl)
        controls = np.zeros((n, nstep, model.nu + 6 * model.nbody))
        controls[:, :, : model.nu] = ctrl
        # A joint-torque burst moves its drive's target by torque / kp: the servo then adds
        # that torque, its whole torque still clamped to the joint's strength.
        for burst, steps in enumerate(plan.span_steps if plan.torque_hinges else ()):
            torques, keep = plan.torque_profiles(genomes, burst), steps < nstep  # N·m
            for gene, hinges in enumerate(plan.torque_hinges):
                for actuator in (model.actuator(hinge).id for hinge in hinges):
                    kp = model.actuator_gainprm[actuator, 0]
                    controls[:, steps[keep], actuator] += torques[:, keep, gene] / kp
        # xfrc layout: per body (world first) force xyz then torque xyz; z force is index 2.
        z_columns = model.nu + 6 * self.built.body_ids + 2
        for burst, steps in enumerate(plan.force_steps):
            forces = plan.step_forces(genomes, burst, self.timestep)  # N during each of those steps
            steps = steps[steps < nstep]  # a spread burst has a force on every step of its span
            controls[:, steps[:, None], z_columns] += forces[:, None, :]
        return controls

    @property
    def held_steps(self) -> int:
        """Returns the steps a skeleton must stay static to settle (physics.static_time; a
        stage's hold): a settled motion's last held_steps rows are its still run."""
        return int(np.ceil(self.config.physics.static_time / self.timestep))

    @property
    def window_steps(self) -> int:
        """Returns the number of steps during which controls change (ramp and burst)."""
        tone = self.config.tone
        ramp_end = (tone.ramp_start + tone.via_time + tone.ramp_time) / self.timestep
        return int(max(np.ceil(ramp_end), self.plan.last_step + 1))


@dataclass
class Outcome:
    """What the fitness function needs from each skeleton's motion; arrays of length n.

    final_sensors: (n x nsensordata) read-outs at the end. peak_com: highest centre-of-mass
    height, m. peak_foot_lift: highest lift of either foot's lowest sole point, m.
    settled: static for physics.static_time before physics.max_time. end_time: simulated
    time at the end, s. diverged: the physics blew up (non-finite state or stalled time).
    final_state: (n x nstate) mjSTATE_FULLPHYSICS at the end (where a next stage starts).
    """

    final_sensors: np.ndarray
    peak_com: np.ndarray
    peak_foot_lift: np.ndarray
    settled: np.ndarray
    end_time: np.ndarray
    diverged: np.ndarray
    final_state: np.ndarray | None = None
    trajectory: list[np.ndarray] | None = None  # per skeleton (nstep x nstate), if asked
    # Measured when the config's polish weighs them (Simulator.measures_motion), else NaN:
    foot_slide: np.ndarray | None = None  # the worse foot's travel on the floor, m (realism's foot slide)
    jitter: np.ndarray | None = None  # mean |second difference| of the hinge angles, rad/s² (realism's)


class Simulator:
    """Runs batches of genomes through the scene with a persistent native thread pool."""

    def __init__(self, scene: Scene, threads: int = 0):
        self.scene = scene
        self.threads = threads if threads > 0 else (os.cpu_count() or 1)
        self._datas = [mujoco.MjData(scene.model) for _ in range(self.threads)]
        self._pool = mujoco.rollout.Rollout(nthread=self.threads if self.threads > 1 else 0)
        self.steps_simulated = 0
        # Foot slide and jitter per skeleton cost a little on every chunk: measured only
        # when the config's polish weighs them (else NaN, "not measured").
        evolution = scene.config.evolution
        self.measures_motion = evolution.polish > 0 and (
            evolution.polish_slide_weight > 0 or evolution.polish_jitter_weight > 0
        )

    def close(self) -> None:
        self._pool.close()

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, genomes: np.ndarray, keep_trajectory: bool = False) -> Outcome:
        """Returns the outcome of each genome (n x n_active impulses, N·s)."""
        scene, cfg = self.scene, self.scene.config
        model, layout = scene.model, scene.built.sensors
        genomes = np.atleast_2d(np.asarray(genomes, dtype=float))
        n = len(genomes)
        h = scene.timestep
        chunk = max(1, int(round(cfg.physics.chunk_time / h)))
        window = scene.window_steps
        first = int(np.ceil(window / chunk)) * chunk
        max_steps = int(np.ceil(cfg.physics.max_time / h))
        static_needed = scene.held_steps
        qvel = slice(1 + model.nq, 1 + model.nq + model.nv)

        state = np.tile(scene.seated_state, (n, 1))
        peak_com = np.full(n, -np.inf)
        peak_lift = np.full(n, -np.inf)
        static_run = np.zeros(n, dtype=int)
        settled = np.zeros(n, dtype=bool)
        diverged = np.zeros(n, dtype=bool)
        steps_done = np.zeros(n, dtype=int)
        final_sensors = np.zeros((n, model.nsensordata))
        trajectory: list[list[np.ndarray]] | None = [[] for _ in range(n)] if keep_trajectory else None
        # Each foot's travel on the floor (the sole's centre while its lowest corner is on
        # it in two consecutive steps), carried over from chunk to chunk.
        slide = np.zeros((n, layout.n_feet))
        last_centre = np.zeros((n, 1, layout.n_feet, 2))
        last_down = np.zeros((n, 1, layout.n_feet), dtype=bool)
        # Jitter (realism's): the |second difference| of the hinge angles, summed with its
        # count; the last two rows carried over (at first only the start state).
        hinges = 1 + np.concatenate(list(scene.built.hinge_qpos.values()))  # state columns
        shaken, terms = np.zeros(n), np.zeros(n, dtype=int)
        recent = [scene.seated_state[None, hinges]] * n
        active = np.arange(n)
        constant = np.concatenate([scene.standing_ctrl, np.zeros(6 * model.nbody)])[None, None, :]

        t0 = 0
        while len(active):
            nstep = first if t0 == 0 else min(chunk, max_steps - t0)
            controls = scene.window_controls(genomes[active], nstep) if t0 == 0 else constant
            states, sensors = self._pool.rollout(
                [model] * len(active),
                self._datas,
                state[active],
                controls,
                control_spec=CONTROL_SPEC,
                nstep=nstep,
                # Every chunk starts the solver cold, so that a skeleton's motion never
                # depends on what the thread's MjData simulated before (batch, thread).
                initial_warmstart=np.zeros((len(active), model.nv)),
            )
            self.steps_simulated += nstep * len(active)
            expected_time = (t0 + np.arange(1, nstep + 1)) * h
            stalled = np.abs(states[:, :, 0] - expected_time) > 0.5 * h
            bad = ~np.isfinite(states).all(axis=(1, 2)) | stalled.any(axis=1)
            com_z = sensors[:, :, layout.com][:, :, 2]
            soles = sensors[:, :, layout.soles].reshape(len(active), nstep, layout.n_feet, 4, 3)
            foot_lift = soles[..., 2].min(axis=3).max(axis=2)  # (batch x nstep)
            if self.measures_motion:
                centre = np.concatenate([last_centre[active], soles[..., :2].mean(axis=3)], axis=1)
                down = np.concatenate([last_down[active], soles[..., 2].min(axis=3) <= ON_FLOOR], axis=1)
                # (batch x nstep x feet): the step's horizontal travel of each foot on the floor
                travel = np.linalg.norm(np.diff(centre, axis=1), axis=3) * (down[:, 1:] & down[:, :-1])
            peak_com[active] = np.maximum(peak_com[active], com_z.max(axis=1))
            peak_lift[active] = np.maximum(peak_lift[active], foot_lift.max(axis=1))
            speed = np.abs(states[:, :, qvel]).max(axis=2)
            still = speed < cfg.physics.static_speed
            still[:, : max(0, window - t0)] = False  # stillness counts only after the burst
            # Length of the still run ending at each step, carried over from the last chunk.
            steps = np.arange(nstep)
            last_moving = np.maximum.accumulate(np.where(still, -1, steps), axis=1)
            run = np.where(last_moving >= 0, steps - last_moving, static_run[active, None] + steps + 1)
            reached = run >= static_needed
            done_at = np.where(reached.any(axis=1), reached.argmax(axis=1), -1)
            static_run[active] = run[:, -1]
            ended = t0 + nstep >= max_steps
            for row, idx in enumerate(active):
                stop = done_at[row] if done_at[row] >= 0 else nstep - 1
                if trajectory is not None:
                    trajectory[idx].append(states[row, : stop + 1])
                final_sensors[idx] = sensors[row, stop]
                if self.measures_motion:
                    slide[idx] += travel[row, : stop + 1].sum(axis=0)
                    last_centre[idx, 0], last_down[idx, 0] = centre[row, stop + 1], down[row, stop + 1]
                    angles = np.vstack([recent[idx], states[row, : stop + 1][:, hinges]])
                    second = np.abs(np.diff(angles, n=2, axis=0))
                    shaken[idx] += second.sum()
                    terms[idx] += second.size
                    recent[idx] = angles[-2:]
                steps_done[idx] = t0 + stop + 1
                state[idx] = states[row, stop]
            settled[active] = done_at >= 0
            diverged[active] = bad
            keep = (done_at < 0) & ~bad & (not ended)
            active = active[keep]
            t0 += nstep
        settled &= ~diverged
        return Outcome(
            final_sensors=final_sensors,
            peak_com=peak_com,
            peak_foot_lift=peak_lift,
            settled=settled,
            end_time=steps_done * h,
            diverged=diverged,
            final_state=state,
            trajectory=[np.concatenate(t) for t in trajectory] if trajectory is not None else None,
            foot_slide=slide.max(axis=1) if self.measures_motion else np.full(n, np.nan),
            jitter=shaken / np.maximum(terms, 1) / h**2 if self.measures_motion else np.full(n, np.nan),
        )


def _quiet_mujoco_log() -> None:
    """Turns off MuJoCo's warning log (console and MUJOCO_LOG.TXT in the working directory).

    MuJoCo answers an unstable simulation (NaN, infinite or huge acceleration, velocity
    or position) by warning and resetting that skeleton's data, which sets its time back
    to 0; ``Simulator.run`` detects exactly that per skeleton (its time stops matching
    the steps taken), as well as any non-finite state, and the results report it.
    """
    log = mujoco.MjLogConfig.get()
    log.logto_console = False
    log.logto_file = False
    log.set()


@dataclass(frozen=True)
class StageStart:
    """Where a stage after the first starts: where the previous stage settled (its hand-over).

    state: (nstate,) mjSTATE_FULLPHYSICS (its time is set to 0). key_pose: the previous
    stage's key pose, the tone's target there, from which this stage's tone ramps.
    """

    state: np.ndarray
    key_pose: PoseConfig


def make_scene(config: Config, start: StageStart | None = None) -> Scene:
    """Returns the scene of an experiment: skeleton -> model (and props) -> initial pose -> impulses.

    start: for a stage after the first, its chained start; None: the config's start pose,
    settled (``initial_pose``)."""
    _quiet_mujoco_log()
    skeleton = load_skeleton(config.skeleton)
    built = build_model(skeleton, config.physics, config.tone)
    if config.scene.seat.enabled:  # placed under the start pose, so the model is built twice
        pose = config.poses.seated
        if config.start is not None and config.start.seat:  # found for the body; the seat goes under it
            pose = found_start(built, config).pose
        seated = checked_pose(built, pose, "poses.seated")
        seat = seat_under_hips(built, seated, config.scene.seat)
        built = build_model(skeleton, config.physics, config.tone, props=(seat,))
    plan = make_plan(skeleton, config.forces, config.physics.timestep)
    if start is not None:
        standing_pose, found_key = key_pose(built, config)
        standing = checked_pose(built, standing_pose, "poses.standing")[built.actuator_of_qpos]
        via = checked_pose(built, config.poses.via, "poses.via")[built.actuator_of_qpos]
        ctrl = checked_pose(built, start.key_pose, "the previous stage's key_pose")[built.actuator_of_qpos]
        state = np.array(start.state, dtype=float)
        state[0] = 0.0  # mjSTATE_FULLPHYSICS begins with the time
        settling = np.empty((0, built.model.nq))
        return Scene(
            built,
            plan,
            config,
            state,
            ctrl,
            standing,
            via,
            settling,
            chained=True,
            key_pose=standing_pose,
            found_key_pose=found_key,
        )
    initial = make_initial_pose(built, config)
    return Scene(
        built=built,
        plan=plan,
        config=config,
        seated_state=initial.seated_state,
        seated_ctrl=initial.seated_ctrl,
        standing_ctrl=initial.standing_ctrl,
        via_ctrl=initial.via_ctrl,
        settling=initial.settling,
        found_start=initial.found,
        key_pose=initial.key_pose,
        found_key_pose=initial.found_key_pose,
    )
