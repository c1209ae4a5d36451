"""Results a person can look at: the live iteration table and the run directory's files.

Files are written atomically (temporary file in the same directory, fsync, rename), so
an interrupted run never leaves a half-written file; Ctrl-C or SIGTERM during a write
takes effect once the write is complete.
"""

from __future__ import annotations

import io
import json
import math
import os
import platform
import signal
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from skelevo.config import Config
from skelevo.errors import ConfigError
from skelevo.evolution import EvolutionResult
from skelevo.impulses import ImpulsePlan
from skelevo.optimizers import Iteration
from skelevo.record import IterationRecord

_DEFERRED = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Holds Ctrl-C and SIGTERM until the block ends (they are delivered then)."""
    if not hasattr(signal, "pthread_sigmask"):  # not on every platform; the rename is still atomic
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def machine_info() -> dict:
    """Returns the versions and platform a result was produced with."""
    import mujoco

    from skelevo import __version__

    return {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "skelevo": __version__,
        "platform": platform.platform(),
    }


def write_atomic(path: Path, data: bytes) -> None:
    """Writes data to path so that path holds either the old or the whole new content."""
    path = Path(path)
    with _signals_deferred():
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it owner-only; results are for reading
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable_file(path: Path, field: str = "out") -> None:
    """Raises ConfigError (about ``field``) unless a file can be written at path (before
    any long work)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError("is a directory, expected a file name", field=field, value=path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"directory {parent} does not exist", field=field, value=path)
    if not os.access(parent, os.W_OK):
        raise ConfigError(f"directory {parent} is not writable", field=field, value=path)


def write_json(path: Path, obj: Any) -> None:
    write_atomic(path, (json.dumps(jsonable(obj), indent=1) + "\n").encode())


def write_npy(path: Path, array: np.ndarray) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array), allow_pickle=False)
    write_atomic(path, buffer.getvalue())


def jsonable(value: Any) -> Any:
    """Returns value with arrays as lists and numpy scalars as Python's; non-finite floats
    as None (JSON has no inf)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None  # JSON has no inf; None means diverged
    return value


def _one_based(indices: list[int]) -> list[int]:
    return [i + 1 for i in indices]


def skeleton_record(metrics: dict[str, np.ndarray], reasons: list[str], forces: np.ndarray, i: int) -> dict:
    """Returns what the files say about skeleton i. metrics: PER_SKELETON name -> (n,)."""
    return {
        "fitness": metrics["psi"][i],
        "standing": metrics["standing"][i],
        "outcome": reasons[i],
        "settled": metrics["settled"][i],
        "peak_com_height_m": metrics["peak_com"][i],
        "peak_foot_lift_m": metrics["peak_foot_lift"][i],
        "total_impulse_body_weight_s": metrics["impulse_bw"][i],
        "forces_Ns": forces[i],
    }


def iteration_record(row: Iteration) -> dict:
    """Returns one history entry of result.json (skeleton indices 1-based, as in the paper)."""
    return {
        "iteration": row.iteration,
        "evaluations": row.evaluations,
        "diverged": row.diverged,
        "best": row.best + 1,
        "cloned": _one_based(row.cloned),
        "elite": _one_based(row.elite),
        "fitness": row.fitness,
        "standing": row.standing,
        "skeletons": [
            {"index": i + 1, **skeleton_record(row.skeletons, row.reasons, row.forces, i)}
            for i in range(len(row.fitness))
        ],
    }


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Returns the Wilson score 95 % interval of a proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def outcome_record(result: EvolutionResult) -> dict:
    """Returns what result.json says of an evolution's end: its best (1-based index,
    forces, fitness, standing), how many stand, and the history."""
    last = result.history[-1]
    return {
        "best": {
            "index": last.best + 1,
            "forces_Ns": last.forces[last.best],
            "fitness": last.fitness[last.best],
            "standing": last.standing[last.best],
        },
        "standing_at_end": int(last.standing.sum()),
        "history": [iteration_record(row) for row in result.history],
    }


def resumed_timings(earlier: dict | None, started: float, evaluator) -> dict:
    """Returns a run's timings so far: wall s and simulated steps since ``started`` (a
    perf_counter reading) added to those of the checkpoint it resumed (``earlier``)."""
    earlier = earlier or {"wall_s": 0.0, "simulated_steps": 0, "resumes": -1}
    return {
        "wall_s": earlier["wall_s"] + time.perf_counter() - started,
        "simulated_steps": earlier["simulated_steps"] + evaluator.steps_simulated,
        "resumes": earlier["resumes"] + 1,
    }


def result_record(config: Config, plan: ImpulsePlan, result: EvolutionResult, extra: dict) -> dict:
    """Returns the content of result.json."""
    return {
        "success": result.success,
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "diverged_evaluations": result.diverged,
        "seed": config.seed,
        "population_size": config.evolution.population,
        "active_bones": list(plan.bones),
        **outcome_record(result),
        **extra,
        "config": config.model_dump(),
    }


TABLE_HEADER = (
    f"{'iter':>4}  {'best':>4}  {'cloned + mutated':<28}  {'elite':<28}  {'best Psi':>9}  {'standing':>8}  diverged"
)


def _indices(indices: list[int]) -> str:
    text = ",".join(str(i + 1) for i in indices) or "-"
    return text if len(text) <= 28 else text[:25] + "..."


def print_row(row: IterationRecord, out: TextIO) -> None:
    """Prints one row of the live iteration table (Table II, plus best Psi, how many stand,
    and how many of this iteration's simulations diverged)."""
    best_psi = row.best_member.fitness
    psi_text = f"{best_psi:9.4f}" if math.isfinite(best_psi) else f"{'inf':>9}"
    print(
        f"{row.iteration:>4}  {row.best + 1:>4}  {_indices(row.cloned):<28}  {_indices(row.elite):<28}  "
        f"{psi_text}  {int(row.standing.sum()):>4}/{len(row.members):<3}  {row.diverged:>8}",
        file=out,
        flush=True,
    )
