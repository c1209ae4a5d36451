"""Where evaluations run: in this process (native threads) or on a Ray cluster.

``open_evaluator`` returns the backend a command asked for; every backend wraps
``skelevo.evaluator.evaluate`` and gives the same fitness for the same genomes.
"""

from __future__ import annotations

from skelevo.config import Config
from skelevo.errors import ConfigError
from skelevo.evaluator import Backend, Evaluator
from skelevo.simulation import StageStart

BACKENDS = ("threads", "ray")


class BackendError(ConfigError):
    """A backend option, cluster or missing package that a person can fix (one line, exit 2)."""


def check_options(
    backend: str = "threads",
    address: str | None = None,
    workers: int | None = None,
    batch_size: int | None = None,
) -> None:
    """Raises BackendError unless ``backend`` is known and its options are in range
    (before anything is built or written)."""
    if backend not in BACKENDS:
        raise BackendError(f"expected one of {', '.join(BACKENDS)}, found {backend!r}", field="backend")
    ray_options = {"address": address, "workers": workers, "batch_size": batch_size}
    if backend != "ray":
        given = [name for name, value in ray_options.items() if value is not None]
        if given:
            raise BackendError("needs {backend} ray", field=given[0], mentions=("backend",))
    for name in ("workers", "batch_size"):
        if ray_options[name] is not None and ray_options[name] < 1:
            raise BackendError(f"expected a number >= 1, found {ray_options[name]}", field=name)


def open_evaluator(
    config: Config,
    backend: str = "threads",
    address: str | None = None,
    workers: int | None = None,
    batch_size: int | None = None,
    start: StageStart | None = None,
) -> Backend:
    """Returns the evaluator of ``backend`` for the experiment of ``config`` (start: a
    chained stage's, ``skelevo.stages``).

    address, workers, batch_size: Ray options (see ``skelevo.backends.ray``); raises
    BackendError when one is given for another backend or is out of range.
    """
    check_options(backend, address, workers, batch_size)
    if backend != "ray":
        return Evaluator(config, start=start)
    from skelevo.backends.ray import RayEvaluator

    return RayEvaluator(config, address=address, workers=workers, batch_size=batch_size, start=start)
