"""The run's checkpoint: everything needed to resume it, written after every iteration.

``checkpoint.json`` holds the ask/tell history of the run (every genome simulated and
the evaluator's record of it), the iteration and evaluation counts, the random
generator's state (``rng.bit_generator.state``) after the last iteration, the current
population and its fitness, and a digest of the config (all but the iteration limit: a
run that ran out of iterations may go on with more, ``rundir.go_on``). Resuming replays the history
through a fresh optimizer of the same seed, without simulating: the optimizer must ask
for exactly the stored genomes, end with the stored population and fitness, and leave
its generator in the stored state, or the resume is refused. That works for any
deterministic ask/tell optimizer, and nothing is pickled.

The file is plain JSON (non-finite numbers as the strings "inf", "-inf", "nan"), written
atomically, with a SHA-256 of its content: a truncated or garbled file is one clear
error, never a wrong resume.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from skelevo.config import Config
from skelevo.errors import ConfigError
from skelevo.evolution import EvolutionResult, Step
from skelevo.optimizers import PER_SKELETON, Optimizer, Records
from skelevo.results import write_atomic

CHECKPOINT = "checkpoint.json"
FORMAT = "skelevo checkpoint 1"
_BOOLEAN = {"standing", "settled", "diverged"}


def config_digest(config: Config) -> str:
    """Returns a SHA-256 of the config, ignoring ``threads`` (results do not depend on it)
    and ``evolution.max_iterations`` (a run that ran out of iterations may go on with
    more: the history it replays is the same under any limit, and the replay checks it)."""
    data = config.model_dump(exclude={"threads": True, "evolution": {"max_iterations"}})
    for stage in data.get("stages", []):  # a limit given for the whole run is each stage's too (config.with_overrides)
        stage["evolution"].pop("max_iterations", None)
    return _sha256(data)


def _older_digest(config: Config) -> str:
    """The digest of checkpoints written before the limit was ignored: still resumable."""
    return _sha256(config.model_dump(exclude={"threads"}))


def _sha256(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _floats(values: np.ndarray) -> list:
    return [v if math.isfinite(v) else str(v) for v in np.asarray(values, dtype=float).ravel().tolist()]


def _records_json(records: Records) -> dict:
    data: dict[str, list] = {
        k: (np.asarray(v, dtype=bool).tolist() if k in _BOOLEAN else _floats(v)) for k, v in records.metrics.items()
    }
    data["reasons"] = list(records.reasons)
    return data


def save_checkpoint(
    run_dir: Path, config: Config, optimizer: Optimizer, result: EvolutionResult, timings: dict, name: str = CHECKPOINT
) -> None:
    """Writes the checkpoint of ``result`` (the run so far) into the run directory as
    ``name`` (a staged run keeps one per stage)."""
    last = result.history[-1]
    body = {
        "optimizer": optimizer.name,
        "config_sha256": config_digest(config),
        "iteration": result.iterations,
        "evaluations": result.evaluations,
        "finished": optimizer.finished,
        "rng_state": optimizer.rng.bit_generator.state,
        "population": [_floats(row) for row in last.forces],
        "fitness": _floats(last.fitness),
        "steps": [
            {"genomes": [_floats(g) for g in step.genomes], "records": _records_json(step.records)}
            for step in result.steps
        ],
        "timings": timings,
    }
    document = {"format": FORMAT, "sha256": _sha256(body), "body": body}
    write_atomic(Path(run_dir) / name, (json.dumps(document, allow_nan=False) + "\n").encode())


def saved_digest(path: Path) -> str | None:
    """Returns the config digest a checkpoint file was written for (None: no readable one)."""
    try:
        return str(json.loads(Path(path).read_text())["body"]["config_sha256"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def saved_iteration(run_dir: Path, name: str = CHECKPOINT) -> int:
    """Returns the last iteration the run directory's checkpoint holds (0: none readable)."""
    try:
        return int(json.loads((Path(run_dir) / name).read_text())["body"]["iteration"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


class Checkpoint:
    """A validated checkpoint: its steps, and what the replayed run must end with."""

    def __init__(self, path: Path, body: dict, n_active: int):
        self.path = path
        self.optimizer: str = body["optimizer"]
        self.config_sha256: str = body["config_sha256"]
        self.iteration: int = body["iteration"]
        self.rng_state: dict = body["rng_state"]
        self.timings: dict = body["timings"]
        self.steps = [self._step(s, n_active) for s in body["steps"]]
        self.population = self._array(body["population"], float)
        self.fitness = self._array(body["fitness"], float)
        evaluations = sum(len(s.genomes) for s in self.steps)
        if len(self.steps) != self.iteration or evaluations != body["evaluations"] or self.iteration < 1:
            raise ValueError("iteration or evaluation counts disagree with the stored steps")
        if not isinstance(self.rng_state, dict):
            raise ValueError("rng_state must be a table")
        if not all(isinstance(self.timings.get(k), (int, float)) for k in ("wall_s", "simulated_steps", "resumes")):
            raise ValueError("timings must hold wall_s, simulated_steps and resumes")

    @staticmethod
    def _array(values: list, dtype: type) -> np.ndarray:
        if dtype is bool:
            if not all(isinstance(v, bool) for v in values):
                raise ValueError("expected true/false values")
            return np.array(values, dtype=bool)
        if not all(isinstance(v, (int, float)) or v in ("inf", "-inf", "nan") for v in np.ravel(values).tolist()):
            raise ValueError("expected numbers")
        return np.array(values, dtype=float)

    def _step(self, step: dict, n_active: int) -> Step:
        genomes = self._array(step["genomes"], float) if step["genomes"] else np.zeros((0, n_active))
        if genomes.ndim != 2 or genomes.shape[1] != n_active:
            raise ValueError(f"genomes must be rows of {n_active} forces")
        raw = step["records"]
        metrics = {k: self._array(raw[k], bool if k in _BOOLEAN else float) for k in PER_SKELETON}
        reasons = raw["reasons"]
        if not all(isinstance(r, str) for r in reasons):
            raise ValueError("reasons must be strings")
        if any(len(v) != len(genomes) for v in (*metrics.values(), reasons)):
            raise ValueError("every genome needs one record")
        return Step(genomes, Records(metrics, list(reasons)))

    def check_replay(self, optimizer: Optimizer, result: EvolutionResult) -> None:
        """Raises ConfigError unless a replay of this checkpoint ended where the run did."""
        last = result.history[-1]
        same = (
            last.forces.shape == self.population.shape
            and np.array_equal(last.forces, self.population)
            and np.array_equal(last.fitness, self.fitness, equal_nan=True)
            and optimizer.rng.bit_generator.state == self.rng_state
        )
        if not same:
            raise ConfigError(f"{self.path}: replaying its history does not reach its stored state (changed code?)")


def load_checkpoint(
    run_dir: Path, config: Config, optimizer: str, n_active: int, name: str = CHECKPOINT
) -> Checkpoint | None:
    """Returns the run directory's checkpoint ``name``, None if it has none yet; raises
    ConfigError (one line) if it is unreadable, corrupted, or of another config or optimizer."""
    path = Path(run_dir) / name
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the checkpoint ({exc})") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: truncated or not JSON ({exc.msg} at line {exc.lineno}); cannot resume") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT or "body" not in document:
        raise ConfigError(f"{path}: not a skelevo checkpoint (expected format {FORMAT!r})")
    if _sha256(document["body"]) != document.get("sha256"):
        raise ConfigError(f"{path}: checksum mismatch, the file is corrupted; cannot resume")
    body = document["body"]
    try:
        checkpoint = Checkpoint(path, body, n_active)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(f"{path}: malformed checkpoint ({exc}); cannot resume") from None
    if checkpoint.config_sha256 not in (config_digest(config), _older_digest(config)):
        raise ConfigError(f"{path}: written for another config than {Path(run_dir) / 'config.toml'}")
    if checkpoint.optimizer != optimizer:
        raise ConfigError(f"{path}: written by optimizer {checkpoint.optimizer!r}, not {optimizer!r}")
    return checkpoint
