"""Standing rate of random force vectors from a start found by skelevo.start_pose, per body.

For each skeleton (a shipped name or a .skeleton.toml path) the posture's start is found
(``find_start_pose``), put in as ``poses.seated`` (placed), and N random vectors from the
initial distribution are evaluated; a variant (a partial config, the same keys as a
--config file) may be applied on top. How the numbers in docs/method.md, "Start poses
found", were measured.

    .venv/bin/python tools/start_sweep.py crouch adult-male,f.skeleton.toml 100 '{"tone": {"damping": 0.35}}'
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from skelevo.config import load_config, with_overrides
from skelevo.evaluator import Evaluator
from skelevo.model import build_model
from skelevo.results import wilson_interval
from skelevo.skeleton import load_skeleton
from skelevo.start_pose import find_start_pose


def main() -> None:
    posture, skeletons = sys.argv[1], sys.argv[2].split(",")
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 100
    variant = json.loads(sys.argv[4]) if len(sys.argv) > 4 else {}
    seed = int(sys.argv[5]) if len(sys.argv) > 5 else 123
    for skeleton in skeletons:
        config = with_overrides(load_config(skeleton=skeleton), {"threads": 1, **variant}, "variant")
        built = build_model(load_skeleton(config.skeleton), config.physics, config.tone)
        started = time.perf_counter()
        found = find_start_pose(built, config, posture)
        found_s = time.perf_counter() - started
        start = {"poses": {"seated": found.pose.model_dump(), "reach": "placed"}}
        config = with_overrides(config, start, "found start")
        with Evaluator(config) as evaluator:
            genomes = evaluator.plan.sample(np.random.default_rng(seed), n)
            fitness = [evaluator(genomes[i : i + 100]) for i in range(0, n, 100)]
        standing = sum(int(f.standing.sum()) for f in fitness)
        lo, hi = wilson_interval(standing, n)
        print(
            f"{skeleton}: {standing}/{n} stand ({100 * standing / n:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %);"
            f" start found in {found_s:.1f} s: {json.dumps(found.pose.model_dump())}",
            flush=True,
        )


if __name__ == "__main__":
    main()
