"""Eq. (1): each active bone receives a burst of chi vertical impulses at tau + k*dt.

A genome is one impulse per active bone, in N·s; the burst repeats that impulse chi
times, so the total external impulse of a skeleton is chi * sum(genome). An impulse J
is applied as a vertical force J / h during the one physics step of length h that
contains its instant, so results do not depend on the timestep beyond that rounding.

With ``forces.spread`` (not in the paper) each burst is instead one constant force over
its span [tau, tau + chi * dt), carrying the same total impulse: the body is lifted
steadily instead of kicked every dt, so the loaded feet are not unloaded for a few steps
after each kick (when they slide), and the joints do not shake at 1 / dt
(docs/method.md, "Spread bursts").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skelevo.config import ForcesConfig
from skelevo.errors import ConfigError
from skelevo.skeleton import Skeleton


@dataclass(frozen=True)
class ImpulsePlan:
    """How genomes become per-body vertical forces on given steps.

    bones: the active bones' 1-based indices, in genome order (n_active,); with several
    bursts the genome is one such block of genes per burst (n_bursts * n_active genes).
    alpha, beta: feasible interval of each gene, N·s (n_genes,).
    distribution: (n_active x n_bones) share of a gene's impulse that each bone receives.
    steps: the physics step index of each of the chi impulses of each burst (n_bursts x chi).
    force_steps: per burst, the steps on which its force acts: its impulses' steps, or
    with ``spread`` every step of its span.
    """

    bones: tuple[int, ...]
    alpha: np.ndarray
    beta: np.ndarray
    distribution: np.ndarray
    steps: np.ndarray
    force_steps: tuple[np.ndarray, ...]
    spread: bool = False

    @property
    def size(self) -> int:
        """Returns the genome length, one gene per active bone per burst."""
        return len(self.alpha)

    def body_impulses(self, genomes: np.ndarray, burst: int = 0) -> np.ndarray:
        """Returns the vertical impulse each bone receives per instant of a burst, N·s.

        genomes: (n x n_genes) impulses in N·s. Returns (n x n_bones).
        """
        genomes = np.asarray(genomes, dtype=float)
        # A fixed-order sum rather than a matrix product: BLAS may sum in a different
        # order for a different batch size, and the rise is chaotic enough that one ulp
        # changes the outcome. A genome's forces must not depend on its batch.
        out = np.zeros((len(genomes), self.distribution.shape[1]))
        first = burst * len(self.bones)
        for row in range(len(self.bones)):
            out += genomes[:, first + row, None] * self.distribution[row]
        return out

    def step_forces(self, genomes: np.ndarray, burst: int, timestep: float) -> np.ndarray:
        """Returns the vertical force on each bone during each of ``force_steps[burst]``, N
        (n x n_bones): the burst's chi impulses, each in its one step, or spread evenly over
        the span. timestep: s."""
        impulses = self.body_impulses(genomes, burst)
        if not self.spread:
            return impulses / timestep
        return impulses * self.steps.shape[1] / (len(self.force_steps[burst]) * timestep)

    @property
    def first_step(self) -> int:
        """Returns the first step on which any burst's force acts."""
        return min(int(steps[0]) for steps in self.force_steps)

    @property
    def last_step(self) -> int:
        """Returns the last step on which any burst's force acts."""
        return max(int(steps[-1]) for steps in self.force_steps)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Returns n genomes drawn uniformly from the feasible intervals, (n x n_active)."""
        return rng.uniform(self.alpha, self.beta, size=(n, self.size))


def resolve_bone(skeleton: Skeleton, key: int | str, where: str) -> int:
    """Returns the 1-based index of a bone named by index or name, or raises ConfigError."""
    try:
        return skeleton.bone(key).index
    except KeyError:
        names = ", ".join(b.name for b in skeleton.bones)
        raise ConfigError(f"{where}: unknown bone {key!r}; bones are 1..{len(skeleton.bones)} or {names}") from None


def make_plan(skeleton: Skeleton, forces: ForcesConfig, timestep: float) -> ImpulsePlan:
    """Returns the impulse plan for a skeleton; ``timestep`` in s."""
    if forces.active_bones == "auto":
        raise ConfigError('forces.active_bones = "auto" is resolved by skelevo.bone_screen before a plan is made')
    bones = tuple(resolve_bone(skeleton, key, "forces.active_bones") for key in forces.active_bones)
    if len(set(bones)) != len(bones):
        raise ConfigError("forces.active_bones: a bone is listed twice")
    # Intervals of bones that are not active are ignored, so that a config can change the
    # active bones without deleting the default's per-bone intervals; names are checked.
    intervals = {resolve_bone(skeleton, k, f"forces.intervals.{k}"): v for k, v in forces.intervals.items()}
    scale = skeleton.mass / forces.reference_mass  # same velocity change per gene for every body
    alpha = scale * np.array([intervals.get(b, forces.interval)[0] for b in bones], dtype=float)
    beta = scale * np.array([intervals.get(b, forces.interval)[1] for b in bones], dtype=float)

    n_bones = len(skeleton.bones)
    distribution = np.zeros((len(bones), n_bones))
    for row, index in enumerate(bones):
        group = [skeleton.bone(index)]
        if forces.propagation == "descendants":
            group += list(skeleton.forward_sequence(index))
        total = sum(b.mass for b in group)
        for b in group:
            distribution[row, b.index - 1] = b.mass / total
    starts = [forces.tau, *forces.extra_bursts]
    times = np.array(starts)[:, None] + forces.dt * np.arange(1, forces.chi + 1)
    steps = np.floor(times / timestep + 1e-9).astype(int)
    if len(set(steps[0].tolist())) != forces.chi:
        raise ConfigError(f"forces.dt: {forces.dt:g} s is shorter than the physics timestep {timestep:g} s")
    if forces.spread:  # the steps whose start lies in [start, start + chi * dt)
        ends = np.array(starts) + forces.chi * forces.dt
        force_steps = tuple(
            np.arange(np.ceil(a / timestep - 1e-9), np.ceil(b / timestep - 1e-9), dtype=int)
            for a, b in zip(starts, ends, strict=True)
        )
    else:
        force_steps = tuple(steps)
    scales = forces.burst_scales or [1.0] * len(starts)
    return ImpulsePlan(
        bones=bones,
        alpha=np.concatenate([k * alpha for k in scales]),
        beta=np.concatenate([k * beta for k in scales]),
        distribution=distribution,
        steps=steps,
        force_steps=force_steps,
        spread=forces.spread,
    )
