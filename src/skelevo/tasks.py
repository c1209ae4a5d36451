"""Tasks as data: what the skeletons start from and what counts as standing up.

A task is a TOML file (``data/tasks/NAME.task.toml``, or any path ending in ``.toml``) of
partial config sections, the same keys as a ``--config`` file: its start pose and how it
is reached (``poses``), the tone (``tone``), the active bones and their intervals
(``forces``), the goal boxes and limits (``fitness``) and props such as a seat
(``scene``). It is applied over the shipped defaults, before the user's config file:

    defaults < task < task's [skeleton.NAME] section < --config file < command line

A ``[skeleton.NAME]`` table holds what one skeleton needs on top of the task (e.g. a
body with shorter arms puts its hands down with another shoulder angle); NAME is a
shipped skeleton name or a skeleton file's name without ``.skeleton.toml``. The task's
``description`` says in one line what it is.

A task may also name its ``[start]`` (a posture and the parts that rest on the floor, for
``skelevo.start_pose``) and an ordered list of ``[[stages]]``, each with a name, hold
time, key pose, goal and partial sections of its own (``config.StageConfig``), learned
stage by stage (``skelevo.stages``):

    defaults < task < stage < --config file < command line
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from skelevo.errors import ConfigError

TASK_KEYS = {
    "description", "skeleton", "start", "stages", "physics", "poses", "tone", "forces", "fitness", "scene", "evolution"
}  # fmt: skip


def shipped_tasks() -> list[str]:
    """Returns the names of the tasks shipped in ``data/tasks/`` (``NAME.task.toml``)."""
    files = (resources.files("skelevo") / "data" / "tasks").iterdir()
    return sorted(f.name.removesuffix(".task.toml") for f in files if f.name.endswith(".task.toml"))


def skeleton_key(skeleton: str) -> str:
    """Returns the name a task's ``[skeleton.NAME]`` table uses for a skeleton name or path."""
    return Path(skeleton).name.removesuffix(".toml").removesuffix(".skeleton")


def load_task(name_or_path: str) -> tuple[dict, str, str]:
    """Returns (the task document, its source name, its text) of a shipped task name or a
    .toml path."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        try:
            text, source = path.read_text(), str(path)
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read task file ({exc.strerror})") from None
    else:
        res = resources.files("skelevo") / "data" / "tasks" / f"{name_or_path}.task.toml"
        if not res.is_file():
            shipped = ", ".join(shipped_tasks())
            raise ConfigError(f"unknown task {name_or_path!r}; shipped: {shipped} (or a path to a .toml file)")
        text, source = res.read_text(), f"task {name_or_path!r}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: TOML syntax error: {exc}") from None
    unknown = sorted(set(data) - TASK_KEYS)
    if unknown:
        raise ConfigError(f"{source}: unknown key {unknown[0]!r}; a task sets {', '.join(sorted(TASK_KEYS))}")
    if "stages" in data and (not isinstance(data["stages"], list) or not data["stages"]):
        line = next((n for n, t in enumerate(text.splitlines(), 1) if t.split("=")[0].strip() == "stages"), None)
        where = f"stages (line {line})" if line else "stages"
        raise ConfigError(f"{source}: {where}: a task needs at least one [[stages]] table (or no stages key)")
    sections = data.get("skeleton", {})
    if not isinstance(sections, dict) or not all(isinstance(v, dict) for v in sections.values()):
        raise ConfigError(f"{source}: skeleton must be a table of [skeleton.NAME] sections")
    return data, source, text


def task_overrides(task: dict, skeleton: str) -> tuple[dict, dict]:
    """Returns the partial configs a task document sets: for every skeleton, and on top of
    that for this one (a skeleton name or path)."""
    base = {k: v for k, v in task.items() if k not in ("description", "skeleton")}
    return base, task.get("skeleton", {}).get(skeleton_key(skeleton), {})
