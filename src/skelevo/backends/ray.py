"""Evaluations and independent runs on a Ray cluster (``pip install 'skelevo[ray]'``).

``RayEvaluator`` is the Ray backend of ``skelevo.evaluator``: it starts one actor per
worker, each of which builds the scene once from the config and keeps a ``Simulator``
(one native thread, one CPU); the genomes of a call are split into batches, dealt to the
workers in turn, and their fitness merged back in order. A genome's outcome does not
depend on its batch, so the result is the in-process backend's, bit for bit; each worker
checks that it regenerates this process's seated state exactly (same MuJoCo, same
machine kind) before it is used.

``map_runs`` maps a picklable top-level function over tuples of arguments as Ray tasks
and yields the results in order (``skelevo bench reproduce --backend ray``:
``skelevo.bench.reproduce(..., map_runs=...)``).

Faults: a worker process that dies costs a retry, not the run. Actors restart (and
rebuild their scene) up to ``RETRIES`` times and their calls are retried; tasks are
retried as often. Evaluation is a pure function of the genomes, so a retry gives the
same answer.

Where: without an address a private single-machine cluster is started on loopback
(127.0.0.1 only) and stopped at the end; with ``address`` ("auto" or HOST:PORT) an
existing cluster is joined and left running. If this process is already connected to
Ray, that connection is used and left open. Ray is imported only here and only when
needed, so the rest of skelevo works without it.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import os
import socket
import tempfile
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from skelevo.backends import BackendError
from skelevo.config import Config
from skelevo.evaluator import Evaluator, merge
from skelevo.fitness import Fitness
from skelevo.impulses import ImpulsePlan
from skelevo.simulation import StageStart, make_scene
from skelevo.skeleton import skeleton_text

INSTALL_HINT = "the ray backend needs Ray, which is not installed: pip install 'skelevo[ray]'"
LOOPBACK = "127.0.0.1"
RETRIES = 3  # restarts of a dead worker, and retries of each call or task it was running
# Ray keeps a single-machine cluster on loopback only while this switch is off; it is read
# when ray is imported (ray/_private/ray_constants.py, ray issue #26293). Otherwise its
# servers listen on every interface.
_LOOPBACK_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def _is_loopback(address: str | None) -> bool:
    if address is None:
        return True
    host = address.split("://")[-1].rpartition(":")[0]
    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def import_ray(loopback: bool):
    """Returns the ray module; keeps this process on loopback when ``loopback``.

    Raises BackendError with the install command when Ray is missing."""
    if loopback:
        os.environ[_LOOPBACK_SWITCH] = "0"
    try:
        import ray
    except ImportError:
        raise BackendError(INSTALL_HINT) from None
    if loopback and ray._private.ray_constants.ENABLE_RAY_CLUSTER:
        raise BackendError(f"ray was imported before skelevo could keep it on loopback: set {_LOOPBACK_SWITCH}=0")
    return ray


def _check_reachable(address: str) -> None:
    """Raises BackendError at once when nothing listens at HOST:PORT (Ray itself retries
    for minutes)."""
    if address == "auto":
        return  # ray looks for a cluster started on this machine and says if there is none
    host, _, port = address.split("://")[-1].rpartition(":")
    if not host or not port.isdigit():
        raise BackendError(f"expected auto or HOST:PORT, found {address!r}", field="address")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as exc:
        raise BackendError(
            f"no Ray cluster answers there ({exc.strerror or exc})", field="address", value=address
        ) from None


@contextmanager
def connection(address: str | None = None, cpus: int | None = None) -> Iterator[Any]:
    """Yields the ray module connected to a cluster; disconnects (and stops a cluster it
    started) at the end.

    address: None starts a private cluster on loopback with ``cpus`` CPUs (default: one
    per core); "auto" or HOST:PORT joins a running one. An existing connection of this
    process is used as it is and left open.
    """
    ray = import_ray(loopback=_is_loopback(address))
    if ray.is_initialized():
        yield ray
        return
    if address is None:
        ray.init(
            address="local",  # a new cluster, even where RAY_ADDRESS or `ray start` names another
            num_cpus=cpus or os.cpu_count(),
            include_dashboard=False,
            _node_ip_address=LOOPBACK,
            logging_level=logging.WARNING,
        )
    else:
        _check_reachable(address)
        try:
            ray.init(address=address, logging_level=logging.WARNING)
        except ConnectionError as exc:
            raise BackendError(str(exc), field="address", value=address) from None
    try:
        yield ray
    finally:
        ray.shutdown()


class SceneWorker:
    """A Ray actor: the experiment's scene, built once, and a one-thread simulator."""

    def __init__(self, config: Config, skeleton: str, start: StageStart | None = None):
        # The skeleton travels as text: a file named in the config may exist only on the
        # machine that started the run. start: a chained stage's (skelevo.stages).
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "skeleton.toml"
            path.write_text(skeleton)
            self.evaluator = Evaluator(config.model_copy(update={"skeleton": str(path)}), threads=1, start=start)

    def evaluate(self, genomes: np.ndarray) -> tuple[Fitness, int]:
        """Returns the fitness of each genome and the physics steps it took."""
        before = self.evaluator.steps_simulated
        fitness = self.evaluator(genomes)
        return fitness, self.evaluator.steps_simulated - before

    def seated_state(self) -> np.ndarray:
        return self.evaluator.scene.seated_state

    def pid(self) -> int:
        return os.getpid()


class RayEvaluator:
    """The Ray backend: batches of genomes evaluated by ``workers`` actors.

    batch_size: genomes per call to a worker; default: the genomes of a call divided
    evenly over the workers. start: a chained stage's start (``skelevo.stages``), sent to
    every worker.
    """

    def __init__(
        self,
        config: Config,
        address: str | None = None,
        workers: int | None = None,
        batch_size: int | None = None,
        start: StageStart | None = None,
    ):
        self._stack = ExitStack()
        self._steps = 0
        ray = self._ray = self._stack.enter_context(connection(address, workers))
        try:
            cpus = int(ray.cluster_resources().get("CPU", 0))
            count = workers or cpus
            if count > cpus:
                raise BackendError(f"the Ray cluster has {cpus} CPUs", field="workers", value=count)
            actor = ray.remote(num_cpus=1, max_restarts=RETRIES, max_task_retries=RETRIES)(SceneWorker)
            text = skeleton_text(config.skeleton)
            self._workers = [actor.remote(config, text, start) for _ in range(count)]
            self.batch_size = batch_size
            self.scene = make_scene(config, start)  # while the workers build theirs
            self._check_workers()
        except BaseException:
            self.close()
            raise

    def _check_workers(self) -> None:
        import mujoco

        for state in self._ray.get([w.seated_state.remote() for w in self._workers]):
            if not np.array_equal(state, self.scene.seated_state):
                raise BackendError(
                    f"a Ray worker builds a different seated state than this machine (MuJoCo {mujoco.__version__} "
                    "here): every node needs the same skelevo, MuJoCo and machine kind"
                )

    @property
    def plan(self) -> ImpulsePlan:
        """Returns the active bones, their feasible intervals and the burst's steps."""
        return self.scene.plan

    @property
    def steps_simulated(self) -> int:
        return self._steps

    def describe(self) -> dict:
        return {
            "backend": "ray",
            "ray": self._ray.__version__,
            "workers": len(self._workers),
            "batch_size": self.batch_size,
        }

    def worker_pids(self) -> list[int]:
        """Returns the process id of each worker (they change when a worker restarts)."""
        return self._ray.get([w.pid.remote() for w in self._workers])

    def submit(self, genomes: np.ndarray) -> list:
        """Starts evaluating genomes (n x n_active, N·s); returns what ``collect`` needs."""
        genomes = np.atleast_2d(np.asarray(genomes, dtype=float))
        size = self.batch_size or max(1, math.ceil(len(genomes) / len(self._workers)))
        starts = range(0, len(genomes), size)
        return [
            self._workers[k % len(self._workers)].evaluate.remote(genomes[start : start + size])
            for k, start in enumerate(starts)
        ]

    def collect(self, pending: list) -> Fitness:
        """Returns the fitness of the genomes of a ``submit``, in their order."""
        results = self._ray.get(pending)
        self._steps += sum(steps for _, steps in results)
        return merge([fitness for fitness, _ in results])

    def __call__(self, genomes: np.ndarray) -> Fitness:
        """Returns the fitness of each genome (n x n_active impulses, N·s), in order."""
        return self.collect(self.submit(genomes))

    def close(self) -> None:
        for worker in getattr(self, "_workers", []):
            self._ray.kill(worker, no_restart=True)
        self._workers = []
        self._stack.close()

    def __enter__(self) -> RayEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def map_runs(
    function: Callable[..., Any],
    arguments: Iterable[tuple],
    address: str | None = None,
    workers: int | None = None,
) -> Iterator[Any]:
    """Yields ``function(*args)`` for each tuple of arguments, in their order (as
    ``itertools.starmap``), each computed by a Ray task (one CPU, retried up to RETRIES
    times if its worker dies).

    function: a top-level function (Ray pickles it by reference; every node must be able
    to import it). address: as for ``connection``. workers: how many tasks run at once
    (default: the cluster's CPUs); without an address, the private cluster's CPUs too.
    The connection (and a private cluster) ends when the generator is exhausted or closed.
    """
    with connection(address, workers) as ray:
        task = ray.remote(num_cpus=1, max_retries=RETRIES)(function)
        at_once = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        remaining = iter(arguments)
        pending = deque(task.remote(*args) for _, args in zip(range(at_once), remaining, strict=False))
        while pending:
            result = ray.get(pending.popleft())
            for args in remaining:  # keep at_once in flight
                pending.append(task.remote(*args))
                break
            yield result
