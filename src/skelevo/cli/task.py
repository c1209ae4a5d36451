"""``skelevo task --list``: the shipped tasks."""

from __future__ import annotations

import argparse

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    tk = sub.add_parser("task", help="list the shipped tasks")
    tk.add_argument("--list", action="store_true", required=True, help="list the shipped tasks")
    tk.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo.tasks import load_task, shipped_tasks

    for name in shipped_tasks():
        print(f"{name}: {load_task(name)[0].get('description', '')}")
    return EXIT_OK
