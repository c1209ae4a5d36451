"""Automatic choice of the active bones (the paper's future work): a sensitivity screen.

The paper chooses A_B by hand. ``forces.active_bones = "auto"`` (``skelevo run
--auto-bones``) chooses it instead: ``forces.screen_vectors`` random vectors with every
bone active are evaluated, each bone's interval scaled by keep / n_bones so that the
total impulse is that of a ``keep``-bone vector; the bones are ranked by the Spearman
correlation of their impulse with -Psi (how much pushing on that bone goes with getting
closer to the boxes), a left and a right bone together by their mean, and the best
become the active bones, up to ``forces.auto_keep`` of them, with their intervals from
the config. The screen's evaluations count as part of the run's cost.
"""

from __future__ import annotations

import numpy as np

from skelevo.config import Config
from skelevo.simulation import StageStart


def _ranks(x: np.ndarray) -> np.ndarray:
    """Returns the rank of each entry along axis 0 (ties broken by order), as floats."""
    return np.argsort(np.argsort(x, axis=0, kind="stable"), axis=0).astype(float)


def screen_bones(
    config: Config, rng: np.random.Generator, start: StageStart | None = None
) -> tuple[list[int], np.ndarray, int]:
    """Returns (the chosen bones' 1-based indices in index order, every bone's correlation
    with -Psi (n_bones,), the evaluations the screen spent). start: a chained stage's
    start (``skelevo.stages``); None: the config's start pose."""
    from skelevo.evaluator import Evaluator
    from skelevo.skeleton import load_skeleton

    skeleton = load_skeleton(config.skeleton)
    n_bones, keep = len(skeleton.bones), min(config.forces.auto_keep, len(skeleton.bones))
    every = config.model_copy(
        update={"forces": config.forces.model_copy(update={"active_bones": [b.index for b in skeleton.bones]})}
    )
    with Evaluator(every, start=start) as evaluator:
        plan = evaluator.plan
        # Every bone pushes, so each a keep / n_bones share; joint torques (forces.torques) as they are.
        scale = np.where(np.arange(plan.size) < plan.impulse_genes, keep / n_bones, 1.0)
        genomes = rng.uniform(scale * plan.alpha, scale * plan.beta, size=(config.forces.screen_vectors, plan.size))
        psi = np.concatenate([evaluator(genomes[i : i + 100]).psi for i in range(0, len(genomes), 100)])
    psi = np.where(np.isfinite(psi), psi, np.nanmax(psi[np.isfinite(psi)], initial=10.0) + 1.0)
    g, p = _ranks(genomes[:, :n_bones]), _ranks(-psi)
    g -= g.mean(axis=0)
    p -= p.mean()
    correlation = (g * p[:, None]).sum(axis=0) / np.sqrt((g**2).sum(axis=0) * (p**2).sum() + 1e-300)
    # Left and right bones are kept or dropped together: unequal lifts of the two sides twist
    # the trunk and the body falls to one side (docs/method.md), and with 100 vectors one
    # side's correlation alone is mostly noise. A pair scores the mean of its two.
    groups: dict[str, list[int]] = {}
    for bone in skeleton.bones:
        groups.setdefault(bone.name.removeprefix("L-").removeprefix("R-"), []).append(bone.index)
    ranked = sorted(groups.values(), key=lambda g: -np.mean([correlation[i - 1] for i in g]))
    chosen: list[int] = []
    for group in ranked:
        if len(chosen) + len(group) <= keep:
            chosen += group
    return sorted(chosen), correlation, len(genomes)


def with_screened_bones(
    config: Config, rng: np.random.Generator, start: StageStart | None = None
) -> tuple[Config, np.ndarray, int]:
    """Returns the config with ``forces.active_bones`` chosen by the screen, the
    correlations and the screen's evaluations; a config with a list is returned as is."""
    if config.forces.active_bones != "auto":
        return config, np.array([]), 0
    chosen, correlation, spent = screen_bones(config, rng, start)
    forces = config.forces.model_copy(update={"active_bones": chosen})
    return config.model_copy(update={"forces": forces}), correlation, spent


def screen(config: Config, rng: np.random.Generator, start: StageStart | None = None) -> tuple[Config, dict | None]:
    """Returns the config with its bones chosen by the screen when it says "auto", and what
    the screen chose and spent, as bone_screen.json and result.json record it (part of the
    run's cost; None when the config lists its bones)."""
    if config.forces.active_bones != "auto":
        return config, None
    config, correlation, spent = with_screened_bones(config, rng, start)
    return config, {
        "evaluations": spent,
        "active_bones": list(config.forces.active_bones),
        "correlation_with_minus_psi": correlation.tolist(),  # per bone 1..n, Spearman
    }
