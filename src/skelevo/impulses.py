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

With ``forces.torques`` (not in the paper) the genome also carries joint-torque bursts:
one peak torque per entry and burst, added to the joint's drive over the burst's span
(docs/method.md, "Joint-torque bursts"). They are the body's own, not external help.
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
    torque_hinges: per ``forces.torques`` entry, the hinges its gene drives; these genes
    follow the impulses', one block per burst (n_bursts * n_torques genes, N·m).
    span_steps: per burst, every step of its span [start, start + chi * dt).
    """

    bones: tuple[int, ...]
    alpha: np.ndarray
    beta: np.ndarray
    distribution: np.ndarray
    steps: np.ndarray
    force_steps: tuple[np.ndarray, ...]
    spread: bool = False
    torque_hinges: tuple[tuple[str, ...], ...] = ()
    span_steps: tuple[np.ndarray, ...] = ()

    @property
    def size(self) -> int:
        """Returns the genome length: one gene per active bone per burst, then one per
        torque entry per burst."""
        return len(self.alpha)

    @property
    def impulse_genes(self) -> int:
        """Returns how many of a genome's first genes are impulses (the rest are torques)."""
        return len(self.steps) * len(self.bones)

    def external_impulse(self, genomes: np.ndarray) -> np.ndarray:
        """Returns each genome's total external impulse, N·s (n,): chi times its impulse
        genes; joint torques are internal and not counted."""
        genomes = np.atleast_2d(np.asarray(genomes, dtype=float))
        return self.steps.shape[1] * genomes[:, : self.impulse_genes].sum(axis=1)

    def torque_profiles(self, genomes: np.ndarray, burst: int) -> np.ndarray:
        """Returns the torque of each torque gene on each step of the burst's span, N·m
        (n x n_steps x n_torques): a half sine peaking at the gene, zero at both ends so
        that the drives are not jerked."""
        genomes = np.atleast_2d(np.asarray(genomes, dtype=float))
        span = self.span_steps[burst]
        n_torques = len(self.torque_hinges)
        first = self.impulse_genes + burst * n_torques
        peak = genomes[:, first : first + n_torques]
        phase = (span - span[0] + 0.5) / len(span)  # mid-step, so each step carries its share
        return peak[:, None, :] * np.sin(np.pi * phase)[None, :, None]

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
        """Returns n genomes drawn uniformly from the feasible intervals, (n x size)."""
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
    ends = np.array(starts) + forces.chi * forces.dt
    span_steps = tuple(  # the steps whose start lies in [start, start + chi * dt)
        np.arange(np.ceil(a / timestep - 1e-9), np.ceil(b / timestep - 1e-9), dtype=int)
        for a, b in zip(starts, ends, strict=True)
    )
    force_steps = span_steps if forces.spread else tuple(steps)
    scales = forces.burst_scales or [1.0] * len(starts)
    torque_hinges = tuple(resolve_hinges(skeleton, key) for key in forces.torques)
    torque_alpha = scale * np.array([lo for lo, _ in forces.torques.values()], dtype=float)
    torque_beta = scale * np.array([hi for _, hi in forces.torques.values()], dtype=float)
    return ImpulsePlan(
        bones=bones,
        alpha=np.concatenate([k * alpha for k in scales] + [torque_alpha] * len(starts)),
        beta=np.concatenate([k * beta for k in scales] + [torque_beta] * len(starts)),
        distribution=distribution,
        steps=steps,
        force_steps=force_steps,
        spread=forces.spread,
        torque_hinges=torque_hinges,
        span_steps=span_steps,
    )


def resolve_hinges(skeleton: Skeleton, key: str) -> tuple[str, ...]:
    """Returns the hinges ("<joint>:<k>") a forces.torques key names: "R-Knee:0" itself,
    "Knee:0" both sides' (L- and R-), or raises ConfigError."""
    where = f"forces.torques.{key}"
    joint, _, dof = key.rpartition(":")
    hinges = {j.name: len(j.dofs) for j in skeleton.joints if j.type == "hinge"}
    names = [joint] if joint in hinges else [f"{side}{joint}" for side in ("L-", "R-") if f"{side}{joint}" in hinges]
    if not joint or not names:
        known = ", ".join(f"{name}:0..{n - 1}" for name, n in hinges.items())
        raise ConfigError(f"{where}: expected <joint>:<dof> with a hinged joint, one of {known}")
    if not dof.isdigit() or any(int(dof) >= hinges[name] for name in names):
        raise ConfigError(f"{where}: {joint} has dofs 0..{hinges[names[0]] - 1}")
    return tuple(f"{name}:{dof}" for name in names)
