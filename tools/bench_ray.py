"""Throughput of the Ray backend against the in-process one, as a Markdown table.

Evaluates one population of random genomes (drawn from the feasible intervals, seed 0)
with the in-process backend (1 and 2 native threads) and with Ray on a private loopback
cluster (1 and 2 workers, several batch sizes), and prints simulated physics steps per
second for each. Every backend must return the same fitness, bit for bit; the script
stops if one does not. Ray's start and the workers' scene building are not timed: only
the evaluation call is.

    .venv/bin/python tools/bench_ray.py [--population 64] [--batch-sizes 8,16,32,64] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from skelevo.backends.ray import RayEvaluator, connection
from skelevo.config import load_config
from skelevo.evaluator import Evaluator


def _measure(evaluator, genomes: np.ndarray, repeat: int) -> tuple[float, int, np.ndarray]:
    """Returns the shortest wall time (s) of ``repeat`` evaluations, the physics steps of
    one, and its Psi. The shortest is the one least slowed by other work on the machine."""
    walls = []
    for _ in range(repeat):
        before = evaluator.steps_simulated
        started = time.perf_counter()
        fitness = evaluator(genomes)
        walls.append(time.perf_counter() - started)
    return min(walls), evaluator.steps_simulated - before, fitness.psi


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--batch-sizes", default="8,16,32,64", help="comma-separated genomes per worker call")
    parser.add_argument("--workers", default="1,2", help="comma-separated Ray worker counts")
    parser.add_argument("--repeat", type=int, default=2, help="evaluations per row; the shortest counts")
    args = parser.parse_args()
    batch_sizes = [int(b) for b in args.batch_sizes.split(",")]
    worker_counts = [int(w) for w in args.workers.split(",")]

    config = load_config()
    rows = []
    with Evaluator(config, threads=1) as local:
        genomes = local.plan.sample(np.random.default_rng(0), args.population)
        wall, steps, reference = _measure(local, genomes, args.repeat)
        rows.append(("in-process", "1 thread", "-", wall, steps))
    with Evaluator(config, threads=2) as local:
        wall, steps, psi = _measure(local, genomes, args.repeat)
        assert np.array_equal(psi, reference)
        rows.append(("in-process", "2 threads", "-", wall, steps))

    started = time.perf_counter()
    with connection(None, cpus=max(worker_counts)):
        ray_start = time.perf_counter() - started
        for workers in worker_counts:
            with RayEvaluator(config, workers=workers) as cluster:
                for batch_size in batch_sizes:
                    cluster.batch_size = batch_size
                    wall, steps, psi = _measure(cluster, genomes, args.repeat)
                    if not np.array_equal(psi, reference):
                        sys.exit(f"ray, {workers} workers, batch {batch_size}: fitness differs from in-process")
                    rows.append(("ray", f"{workers} worker{'s' * (workers > 1)}", str(batch_size), wall, steps))

    base = rows[0][4] / rows[0][3]
    load = os.getloadavg()[0]
    print(f"{args.population} random genomes, best of {args.repeat}, {os.cpu_count()} cores, load average {load:.1f}")
    print(f"private Ray cluster started in {ray_start:.1f} s")
    print("every backend gave the same fitness, bit for bit\n")
    print("| backend | workers | batch size | wall s | simulated steps/s | vs in-process, 1 thread |")
    print("|---|---|---:|---:|---:|---:|")
    for backend, workers, batch, wall, steps in rows:
        rate = steps / wall
        print(f"| {backend} | {workers} | {batch} | {wall:.2f} | {rate:,.0f} | {rate / base:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
