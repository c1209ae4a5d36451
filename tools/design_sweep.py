"""Standing rate of random force vectors for variants of the default experiment.

This is how the design in docs/method.md was chosen. Each variant is a partial config
(the same keys as a --config file) applied over the shipped default; for each, N random
vectors from the initial distribution are evaluated and the number that stand printed.

    .venv/bin/python tools/design_sweep.py '{"damping 0.2": {"tone": {"damping": 0.2}},
                                             "bone": {"forces": {"propagation": "bone"}}}' 400
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from skelevo.config import load_config, with_overrides
from skelevo.evaluator import Evaluator
from skelevo.results import wilson_interval


def main() -> None:
    variants = {"default": {}, **json.loads(sys.argv[1] if len(sys.argv) > 1 else "{}")}
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 123
    for name, override in variants.items():
        # A variant may choose a task and skeleton, whose own sections apply under its keys.
        task, skeleton = override.pop("task", None), override.pop("skeleton", None)
        config = with_overrides(load_config(task=task, skeleton=skeleton), override, name)
        started = time.perf_counter()
        with Evaluator(config) as evaluator:
            genomes = evaluator.plan.sample(np.random.default_rng(seed), n)
            standing = sum(int(evaluator(genomes[i : i + 100]).standing.sum()) for i in range(0, n, 100))
        lo, hi = wilson_interval(standing, n)
        print(
            f"{name}: {standing}/{n} stand ({100 * standing / n:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"
            f"  {time.perf_counter() - started:.0f} s",
            flush=True,
        )


if __name__ == "__main__":
    main()
