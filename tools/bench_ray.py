"""Throughput of the Ray backend against the in-process one, as a Markdown table.

Evaluates one population of random genomes (drawn from the feasible intervals, seed 0)
with the in-process backend (1 and 2 native threads) and with Ray on a private loopback
cluster (1 and 2 workers, several batch sizes), and prints simulated physics steps per
second for each, and per CPU second of the processes that simulate (this process, or
the Ray workers), which says what Ray costs even on a busy machine. Every backend must
return the same fitness, bit for bit; the script stops if one does not. Ray's start and
the workers' scene building are not timed: only the evaluation call is.

    .venv/bin/python tools/bench_ray.py [--population 64] [--batch-sizes 8,16,32,64] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from skelevo.backends.ray import RayEvaluator, connection
from skelevo.config import load_config
from skelevo.evaluator import Evaluator


def _cpu_seconds(pids: list[int]) -> float:
    """Returns the CPU time (user + system, s) the processes have used so far."""
    ticks = 0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks += int(fields[11]) + int(fields[12])  # utime, stime
    return ticks / os.sysconf("SC_CLK_TCK")


def _measure(evaluator, genomes: np.ndarray, repeat: int, pids: list[int]) -> tuple[float, float, int, np.ndarray]:
    """Returns the shortest wall time (s) of ``repeat`` evaluations, the CPU time (s) of
    the processes ``pids`` in it, the physics steps of one, and its Psi. The shortest is
    the one least slowed by other work on the machine."""
    best = (np.inf, np.inf)
    for _ in range(repeat):
        before = evaluator.steps_simulated
        cpu, started = _cpu_seconds(pids), time.perf_counter()
        fitness = evaluator(genomes)
        best = min(best, (time.perf_counter() - started, _cpu_seconds(pids) - cpu))
    return *best, evaluator.steps_simulated - before, fitness.psi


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
        wall, cpu, steps, reference = _measure(local, genomes, args.repeat, [os.getpid()])
        rows.append(("in-process", "1 thread", "-", wall, cpu, steps))
    with Evaluator(config, threads=2) as local:
        wall, cpu, steps, psi = _measure(local, genomes, args.repeat, [os.getpid()])
        assert np.array_equal(psi, reference)
        rows.append(("in-process", "2 threads", "-", wall, cpu, steps))

    started = time.perf_counter()
    with connection(None, cpus=max(worker_counts)):
        ray_start = time.perf_counter() - started
        for workers in worker_counts:
            with RayEvaluator(config, workers=workers) as cluster:
                for batch_size in batch_sizes:
                    cluster.batch_size = batch_size
                    wall, cpu, steps, psi = _measure(cluster, genomes, args.repeat, cluster.worker_pids())
                    if not np.array_equal(psi, reference):
                        sys.exit(f"ray, {workers} workers, batch {batch_size}: fitness differs from in-process")
                    rows.append(("ray", f"{workers} worker{'s' * (workers > 1)}", str(batch_size), wall, cpu, steps))

    base = rows[0][5] / rows[0][3]
    load = os.getloadavg()[0]
    print(f"{args.population} random genomes, best of {args.repeat}, {os.cpu_count()} cores, load average {load:.1f}")
    print(f"private Ray cluster started in {ray_start:.1f} s")
    print("every backend gave the same fitness, bit for bit\n")
    print("| backend | workers | batch size | wall s | simulated steps/s | vs in-process, 1 thread | steps per CPU s |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for backend, workers, batch, wall, cpu, steps in rows:
        rate, per_cpu = steps / wall, steps / cpu
        print(f"| {backend} | {workers} | {batch} | {wall:.2f} | {rate:,.0f} | {rate / base:.2f}x | {per_cpu:,.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
