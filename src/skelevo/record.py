"""A finished run as typed data: ``result.json`` read in one place.

result.json numbers skeletons from 1, left to right, as the paper does; here they are
converted once: ``IterationRecord.best``, ``cloned`` and ``elite`` are 0-based indices
into ``members``, and each ``Member`` keeps its paper number (``number``, 1-based).
Functions that take a member or an iteration from a person (``RunRecord.member``,
``RunRecord.iteration``) take the 1-based numbers the CLI and the iteration table show.
A diverged skeleton's fitness, ``null`` in the file, is ``inf`` here.

A staged run (``skelevo.stages``) records each stage with its own history
(``RunRecord.stages``, ``StageRecord``); its ``history`` is the last stage's, the one
replay, export and render read by default. Stages are named by a 0-based ``stage``
index into ``stages`` (as ``skelevo.stages`` numbers them in code).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skelevo.errors import ConfigError

RESULT = "result.json"


@dataclass(frozen=True, eq=False)  # equal only to itself: it holds arrays
class Member:
    """One skeleton of the population at one iteration."""

    number: int  # 1-based, left to right, as in the paper
    forces: np.ndarray  # (n_active,) impulse per active bone, N·s
    fitness: float  # Psi, m; inf when the simulation diverged
    standing: bool
    outcome: str  # "standing", "diverged", ...
    settled: bool
    peak_com_height: float  # m
    peak_foot_lift: float  # m
    total_impulse: float  # multiples of body weight x 1 s


@dataclass(frozen=True, eq=False)  # equal only to itself: it holds arrays
class IterationRecord:
    """One row of the iteration table (the paper's Table II) with every member."""

    iteration: int  # 1-based
    evaluations: int  # genomes simulated in this iteration
    diverged: int  # of those, how many diverged
    best: int  # 0-based index into members
    cloned: tuple[int, ...]  # 0-based: replaced by mutated clones of the best
    elite: tuple[int, ...]  # 0-based: kept unchanged
    members: tuple[Member, ...]

    @property
    def fitness(self) -> np.ndarray:
        """Returns every member's Psi (population,), m, inf where diverged."""
        return np.array([m.fitness for m in self.members], dtype=float)

    @property
    def standing(self) -> np.ndarray:
        """Returns whether each member stands (population,), bool."""
        return np.array([m.standing for m in self.members], dtype=bool)

    @property
    def best_member(self) -> Member:
        return self.members[self.best]

    @classmethod
    def from_json(cls, row: dict) -> IterationRecord:
        """Returns the record of one history entry of result.json (1-based indices)."""
        return cls(
            iteration=int(row["iteration"]),
            evaluations=int(row["evaluations"]),
            diverged=int(row["diverged"]),
            best=int(row["best"]) - 1,
            cloned=tuple(int(i) - 1 for i in row["cloned"]),
            elite=tuple(int(i) - 1 for i in row["elite"]),
            members=tuple(
                Member(
                    number=int(s["index"]),
                    forces=np.array(s["forces_Ns"], dtype=float),
                    fitness=math.inf if s["fitness"] is None else float(s["fitness"]),
                    standing=bool(s["standing"]),
                    outcome=str(s["outcome"]),
                    settled=bool(s["settled"]),
                    peak_com_height=_number(s["peak_com_height_m"]),
                    peak_foot_lift=_number(s["peak_foot_lift_m"]),
                    total_impulse=_number(s["total_impulse_body_weight_s"]),
                )
                for s in row["skeletons"]
            ),
        )


def _polished_best(polish: dict | None) -> Member | None:
    """Returns the polished best of result.json's ``polish`` (None without polish)."""
    if not polish:
        return None
    if "best" in polish:  # 1-based; the member needing least by polish's own ranking
        best = polish["population"][polish["best"] - 1]
    else:  # a result.json from before the slide weight: ranked by impulse alone
        best = min(polish["population"], key=lambda member: member["impulse_bw"])
    return Member(
        number=int(best["index"]),
        forces=np.array(best["forces_Ns"], dtype=float),
        fitness=0.0,
        standing=True,
        outcome="standing",
        settled=True,
        peak_com_height=math.nan,
        peak_foot_lift=math.nan,
        total_impulse=float(best["impulse_bw"]),
    )


def _number(value) -> float:
    return math.nan if value is None else float(value)


@dataclass(frozen=True, eq=False)  # equal only to itself: it holds arrays
class StageRecord:
    """One stage of a staged run as it went."""

    name: str
    success: bool  # its goal reached (for the paper's optimizer: by every member)
    iterations: int
    evaluations: int
    diverged_evaluations: int
    active_bones: tuple[int, ...]  # 1-based bone indices of the skeleton
    start_state: str  # the file in the run directory holding the state it started from
    standing_at_end: int  # members at the goal at its last iteration
    history: tuple[IterationRecord, ...]

    @property
    def best(self) -> Member:
        """Returns the best member of the stage's last iteration (where the next starts)."""
        return self.history[-1].best_member

    @classmethod
    def from_json(cls, stage: dict) -> StageRecord:
        """Returns the record of one entry of result.json's ``stages``."""
        history = tuple(IterationRecord.from_json(row) for row in stage["history"])
        return cls(
            name=str(stage["name"]),
            success=bool(stage["success"]),
            iterations=int(stage["iterations"]),
            evaluations=int(stage["evaluations"]),
            diverged_evaluations=int(stage.get("diverged_evaluations", 0)),
            active_bones=tuple(int(b) for b in stage.get("active_bones", ())),
            start_state=str(stage["start_state"]),
            standing_at_end=int(stage.get("standing_at_end", int(history[-1].standing.sum()))),
            history=history,
        )


@dataclass(frozen=True, eq=False)  # equal only to itself: it holds arrays
class RunRecord:
    """What a finished run recorded in its directory's result.json."""

    directory: Path
    success: bool  # every member stands at the last iteration
    iterations: int  # of a staged run: over all its stages
    evaluations: int  # genomes simulated (the bone screen's not included)
    diverged_evaluations: int
    seed: int
    population: int
    optimizer: str
    active_bones: tuple[int, ...]  # 1-based bone indices of the skeleton
    standing_at_end: int
    history: tuple[IterationRecord, ...]  # of a staged run: its last stage's
    timings: dict  # wall_s (s), simulated_steps, resumes
    bone_screen: dict | None  # what an auto-bones screen chose and spent
    stages: tuple[StageRecord, ...]  # of a staged run, the stages it ran, in order; else empty
    failed_stage: str | None  # of a staged run that failed, the stage it failed at
    polished: Member | None  # with evolution.polish: the polished best, the motion exported
    document: dict  # result.json as read, for keys not typed here (config, machine)

    @classmethod
    def load(cls, directory: str | Path) -> RunRecord:
        """Returns the record of a finished run directory; raises ConfigError saying what
        is wrong when it holds no readable result.json."""
        directory = Path(directory)
        path = directory / RESULT
        try:
            document = json.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{directory}: no {RESULT} (not a finished run directory)") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read ({exc})") from None
        try:
            stages = tuple(StageRecord.from_json(stage) for stage in document.get("stages") or ())
            history = stages[-1].history if stages else tuple(IterationRecord.from_json(r) for r in document["history"])
            return cls(
                directory=directory,
                success=bool(document["success"]),
                iterations=int(document["iterations"]),
                evaluations=int(document["evaluations"]),
                diverged_evaluations=int(document.get("diverged_evaluations", 0)),
                seed=int(document["seed"]),
                population=int(document["population_size"]),
                optimizer=str(document.get("optimizer", "paper")),
                active_bones=tuple(int(b) for b in document.get("active_bones", ())),
                standing_at_end=int(document.get("standing_at_end", int(history[-1].standing.sum()))),
                history=history,
                timings=dict(document.get("timings", {})),
                bone_screen=document.get("bone_screen"),
                stages=stages,
                failed_stage=document.get("failed_stage"),
                polished=_polished_best(document.get("polish")),
                document=document,
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"{path}: not a skelevo result ({type(exc).__name__}: {exc})") from None

    def stage_index(self, stage: int | None = None) -> int | None:
        """Returns the 0-based index of a stage of a staged run (None: the last it ran),
        None for a run without stages; raises ConfigError (field "stage") when there is no
        such one."""
        if not self.stages:
            if stage is not None:
                raise ConfigError("not a staged run (no stages)", field="stage", value=stage + 1)
            return None
        k = len(self.stages) - 1 if stage is None else stage
        if not 0 <= k < len(self.stages):
            raise ConfigError(f"the run reached stages 1..{len(self.stages)}", field="stage", value=k + 1)
        return k

    def history_of(self, stage: int | None = None) -> tuple[IterationRecord, ...]:
        """Returns the iterations of a stage (0-based; None: the last, or the run's
        history for a run without stages)."""
        k = self.stage_index(stage)
        return self.history if k is None else self.stages[k].history

    def iteration(self, number: int | None = None, stage: int | None = None) -> IterationRecord:
        """Returns iteration ``number`` (1-based; None: the last) of the run (of a staged
        run: of stage ``stage``, 0-based, default the last); raises ConfigError (field
        "iteration") outside its iterations."""
        history = self.history_of(stage)
        if number is None:
            return history[-1]
        if not 1 <= number <= len(history):
            raise ConfigError(f"the run has iterations 1..{len(history)}", field="iteration", value=number)
        return history[number - 1]

    def member(self, number: int | None = None, iteration: int | None = None, stage: int | None = None) -> Member:
        """Returns member ``number`` (1-based; None: the best) of an iteration (1-based;
        None: the last) (of a staged run: of stage ``stage``, 0-based, default the last);
        raises ConfigError (field "member" or "iteration") when there is no such one."""
        last_stage = stage is None or (bool(self.stages) and stage == len(self.stages) - 1)
        if number is None and iteration is None and last_stage and self.polished is not None:
            return self.polished  # the polished best: of the run (of a staged run, of its last stage)
        row = self.iteration(iteration, stage)
        if number is None:
            return row.best_member
        if not 1 <= number <= len(row.members):
            raise ConfigError(f"the run has members 1..{len(row.members)}", field="member", value=number)
        return row.members[number - 1]

    @property
    def best(self) -> Member:
        """Returns the best member of the last iteration (after polish: the polished best)."""
        return self.polished or self.history[-1].best_member
