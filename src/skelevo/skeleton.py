"""The skeletal model of the paper (§III, Table I, Fig. 2): bones, joints and the tree.

A skeleton is data: a TOML file (see ``data/adult-male.skeleton.toml``) lists every bone
with its 1-based index (as in Table I), parent, joint, mass properties and collision
geometry. This module reads such a file into immutable dataclasses and answers the
paper's two questions about the tree: the forward sequence of a bone (all bones below
it) and its backward sequence (the path from it to the root).
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

from skelevo.errors import ConfigError

DEFAULT_SKELETON = "adult-male"


@dataclass(frozen=True)
class Dof:
    """One hinge degree of freedom of a joint.

    axis: unit vector in the parent bone's frame; positive rotation is flexion,
    abduction or the stated direction. range_deg: (min, max) in degrees.
    strength: (negative, positive) torque limits in N·m. kp: tone stiffness in N·m/rad.
    """

    axis: tuple[float, float, float]
    range_deg: tuple[float, float]
    strength: tuple[float, float]
    kp: float


@dataclass(frozen=True)
class Joint:
    """A joint of Table I: the root's free joint, or one to three hinges."""

    name: str
    type: str  # "free" or "hinge"
    dofs: tuple[Dof, ...]


@dataclass(frozen=True)
class Geom:
    """A collision and display primitive in the bone's frame (metres)."""

    type: str  # "box" (half sizes), "sphere" (radius), "capsule" (radius, fromto)
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fromto: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Bone:
    """A rigid bone. Positions are metres in the parent's frame (offset) or its own.

    offset: position of this bone's frame (its proximal joint) in the parent's frame in
    the standing reference pose. com: centre of mass in its own frame. gyration: radii of
    gyration about its own x, y, z axes in metres (inertia = mass * gyration**2).
    joint: None for a bone rigidly attached to its parent.
    """

    index: int
    name: str
    parent: str | None
    offset: tuple[float, float, float]
    mass: float
    com: tuple[float, float, float]
    gyration: tuple[float, float, float]
    geoms: tuple[Geom, ...]
    joint: Joint | None


@dataclass(frozen=True)
class Skeleton:
    """A tree of bones rooted at bone 1, with the bones the fitness function needs."""

    name: str
    stature: float  # metres
    mass: float  # kilograms
    bones: tuple[Bone, ...]
    feet: tuple[str, ...]  # bones whose box's sole corners are the feet of Eq. 2 (B1)
    hips: tuple[str, ...]  # bones whose origins' centroid is the hips of Eq. 3 (B2)
    head: str  # the bone whose first geom's centre is the head of Eq. 4 (B3)
    sex: str = ""
    hands: tuple[str, ...] = ()  # the hand bones (stage goals); () in a file: the leaves not feet or head

    def bone(self, key: int | str) -> Bone:
        """Returns the bone with this 1-based index or name."""
        for bone in self.bones:
            if bone.index == key or bone.name == key:
                return bone
        raise KeyError(f"no bone {key!r} in skeleton {self.name!r}")

    @cached_property
    def joints(self) -> tuple[Joint, ...]:
        """Returns the joints in bone order (Table I's 16 for the default skeleton)."""
        return tuple(b.joint for b in self.bones if b.joint is not None)

    @cached_property
    def _children(self) -> dict[str, tuple[str, ...]]:
        children: dict[str, list[str]] = {b.name: [] for b in self.bones}
        for b in self.bones:
            if b.parent is not None:
                children[b.parent].append(b.name)
        return {k: tuple(v) for k, v in children.items()}

    @cached_property
    def trunk(self) -> tuple[str, ...]:
        """Returns the trunk's bone names, root first: the path from the root to the lowest
        common ancestor of the head and the hands (the chest, from which they hang)."""
        paths = [[self.bone(n).name, *(b.name for b in self.backward_sequence(n))] for n in (self.head, *self.hands)]
        common = set(paths[0]).intersection(*paths[1:])
        top = next(n for n in paths[0] if n in common)  # the lowest one: paths run upwards from the part
        return (top, *(b.name for b in self.backward_sequence(top)))[::-1]

    def children(self, key: int | str) -> tuple[Bone, ...]:
        """Returns the bones directly attached below this one."""
        return tuple(self.bone(n) for n in self._children[self.bone(key).name])

    def forward_sequence(self, key: int | str) -> tuple[Bone, ...]:
        """Returns every bone below this one (its descendants), depth first, itself excluded."""
        out: list[Bone] = []
        stack = list(reversed(self.children(key)))
        while stack:
            bone = stack.pop()
            out.append(bone)
            stack.extend(reversed(self.children(bone.name)))
        return tuple(out)

    def backward_sequence(self, key: int | str) -> tuple[Bone, ...]:
        """Returns the bones from this one's parent up to the root, in that order."""
        out: list[Bone] = []
        bone = self.bone(key)
        while bone.parent is not None:
            bone = self.bone(bone.parent)
            out.append(bone)
        return tuple(out)


def _parse(data: dict, source: str) -> Skeleton:
    def fail(msg: str) -> ConfigError:
        return ConfigError(f"{source}: {msg}")

    try:
        bones = []
        for raw in data["bones"]:
            joint = None
            if "joint" in raw:
                j = raw["joint"]
                kind = j.get("type", "hinge")
                dofs = tuple(
                    Dof(
                        axis=tuple(float(a) for a in d["axis"]),
                        range_deg=tuple(float(r) for r in d["range"]),
                        strength=tuple(float(s) for s in d["strength"]),
                        kp=float(d["kp"]),
                    )
                    for d in j.get("dofs", [])
                )
                if kind == "hinge" and not dofs:
                    raise fail(f"joint {j['name']!r} has no dofs")
                joint = Joint(name=j["name"], type=kind, dofs=dofs)
            geoms = tuple(
                Geom(
                    type=g["type"],
                    size=tuple(float(s) for s in g["size"]),
                    pos=tuple(float(p) for p in g.get("pos", (0.0, 0.0, 0.0))),
                    fromto=tuple(float(p) for p in g["fromto"]) if "fromto" in g else None,
                )
                for g in raw["geoms"]
            )
            bones.append(
                Bone(
                    index=int(raw["index"]),
                    name=raw["name"],
                    parent=raw.get("parent") or None,
                    offset=tuple(float(o) for o in raw["offset"]),
                    mass=float(raw["mass"]),
                    com=tuple(float(c) for c in raw["com"]),
                    gyration=tuple(float(r) for r in raw["gyration"]),
                    geoms=geoms,
                    joint=joint,
                )
            )
        skeleton = Skeleton(
            name=data["name"],
            stature=float(data["stature"]),
            mass=float(data["mass"]),
            bones=tuple(bones),
            feet=tuple(data["feet"]),
            hips=tuple(data["hips"]),
            head=data["head"],
            sex=str(data.get("sex", "")),
            hands=tuple(data.get("hands", ())),
        )
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise fail(f"malformed skeleton data ({type(exc).__name__}: {exc})") from None
    _check_physical(skeleton, fail)
    names = [b.name for b in skeleton.bones]
    if len(set(names)) != len(names):
        raise fail("duplicate bone names")
    if [b.index for b in skeleton.bones] != list(range(1, len(names) + 1)):
        raise fail("bone indices must be 1..N in file order")
    roots = [b for b in skeleton.bones if b.parent is None]
    if len(roots) != 1 or roots[0].index != 1 or roots[0].joint is None or roots[0].joint.type != "free":
        raise fail("bone 1 must be the only root and carry the free joint")
    seen: set[str] = set()
    for b in skeleton.bones:
        if b.parent is not None and b.parent not in seen:
            raise fail(f"bone {b.name!r}: parent {b.parent!r} must be listed before it")
        seen.add(b.name)
    for name in (*skeleton.feet, *skeleton.hips, skeleton.head, *skeleton.hands):
        if name not in seen:
            raise fail(f"unknown bone {name!r} named as foot, hip, head or hand")
    if not skeleton.hands:  # a file from before the hands role: the leaves that are neither feet nor head
        leaves = [b.name for b in skeleton.bones if not skeleton.children(b.name)]
        hands = tuple(n for n in leaves if n not in (*skeleton.feet, skeleton.head))
        skeleton = dataclasses.replace(skeleton, hands=hands)
    return skeleton


GEOM_SIZES = {"box": 3, "sphere": 1, "capsule": 1}  # number of sizes each geom type takes


def _check_physical(skeleton: Skeleton, fail) -> None:
    """Raises ConfigError (through ``fail``) for values no physical body can have."""
    for b in skeleton.bones:
        where = f"bone {b.name!r}"
        if not b.mass > 0 or not all(r > 0 for r in b.gyration):
            raise fail(f"{where}: mass and gyration radii must be > 0")
        if not b.geoms:
            raise fail(f"{where}: needs at least one geom")
        for g in b.geoms:
            if g.type not in GEOM_SIZES:
                raise fail(f"{where}: geom type {g.type!r} is not one of {', '.join(GEOM_SIZES)}")
            if len(g.size) != GEOM_SIZES[g.type] or not all(x > 0 for x in g.size):
                raise fail(f"{where}: a {g.type} takes {GEOM_SIZES[g.type]} positive size(s), found {list(g.size)}")
            if g.type == "capsule" and (g.fromto is None or len(g.fromto) != 6):
                raise fail(f"{where}: a capsule needs fromto = [x1, y1, z1, x2, y2, z2]")
        for k, d in enumerate(b.joint.dofs if b.joint else ()):
            if not d.kp > 0 or min(d.strength) < 0 or not d.range_deg[0] < d.range_deg[1] or not any(d.axis):
                raise fail(f"{where}: dof {k} needs kp > 0, strengths >= 0, range min < max and a non-zero axis")
    total = sum(b.mass for b in skeleton.bones)
    if abs(total - skeleton.mass) > 1e-3 * skeleton.mass:
        raise fail(f"mass = {skeleton.mass:g} kg but the bones weigh {total:g} kg")
    for foot in skeleton.feet:
        if foot in {b.name for b in skeleton.bones} and not any(g.type == "box" for g in skeleton.bone(foot).geoms):
            raise fail(f"foot {foot!r} needs a box geom (its sole corners are the feet of Eq. 2)")


def _locate_skeleton(name_or_path: str) -> tuple[str, str]:
    """Returns (TOML text, source name) of a shipped skeleton name or a .toml path."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        try:
            return path.read_text(), str(path)
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read skeleton file ({exc.strerror})") from None
    res = resources.files("skelevo") / "data" / f"{name_or_path}.skeleton.toml"
    if not res.is_file():
        shipped = ", ".join(shipped_skeletons())
        raise ConfigError(f"unknown skeleton {name_or_path!r}; shipped: {shipped} (or a path to a .toml file)")
    return res.read_text(), f"skeleton {name_or_path!r}"


def shipped_skeletons() -> list[str]:
    """Returns the names of the skeletons shipped in ``data/`` (``NAME.skeleton.toml``)."""
    files = (resources.files("skelevo") / "data").iterdir()
    return sorted(f.name.removesuffix(".skeleton.toml") for f in files if f.name.endswith(".skeleton.toml"))


def skeleton_text(name_or_path: str = DEFAULT_SKELETON) -> str:
    """Returns the TOML text of a shipped skeleton or skeleton file (to store with a run)."""
    return _locate_skeleton(name_or_path)[0]


def load_skeleton(name_or_path: str = DEFAULT_SKELETON) -> Skeleton:
    """Returns a shipped skeleton by name, or the skeleton in a TOML file at a path."""
    return parse_skeleton(*_locate_skeleton(name_or_path))


def parse_skeleton(text: str, source: str) -> Skeleton:
    """Returns the skeleton in the TOML text of a skeleton file; errors name ``source``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: TOML syntax error: {exc}") from None
    return _parse(data, source)
