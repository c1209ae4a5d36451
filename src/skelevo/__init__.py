"""skelevo: force-based evolutionary learning of skeletal motion on MuJoCo.

An implementation of Calatayud, de la Vega-Hazas and Iglesias, "Force-Based Evolutionary
Computation Approach for Automatic Skeletal Motion Learning in Human Animation".

The Python API (``skelevo.experiment``; the CLI is a client of it)::

    import skelevo

    config = skelevo.load_config(task="chair", max_iterations=10)
    run = skelevo.run(config, out="runs/chair", render=False, on_iteration=print)
    print(run.success, run.iterations, run.best.fitness)
    motion = skelevo.replay(run.directory, member=1)   # 1-based, as the table numbers them
    skelevo.export(run.directory)                       # best.bvh, best.glb
    run = skelevo.Run.load("runs/chair")                # any finished run directory

Names are imported when first used, so ``import skelevo`` stays cheap (no MuJoCo).
"""

import os
from importlib import import_module

# MuJoCo picks its OpenGL backend when it is first imported; skelevo renders offscreen
# (no display needed), so EGL unless the user chose another backend.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

_PUBLIC = {
    "load_config": "skelevo.experiment",
    "run": "skelevo.experiment",
    "evaluate": "skelevo.experiment",
    "replay": "skelevo.experiment",
    "export": "skelevo.experiment",
    "render_video": "skelevo.experiment",
    "write_report": "skelevo.experiment",
    "Run": "skelevo.experiment",
    "RunInterrupted": "skelevo.experiment",
    "Evaluation": "skelevo.experiment",
    "RunRecord": "skelevo.record",
    "IterationRecord": "skelevo.record",
    "Member": "skelevo.record",
    "Config": "skelevo.config",
    "ConfigError": "skelevo.errors",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(import_module(_PUBLIC[name]), name)
        globals()[name] = value  # once
        return value
    raise AttributeError(f"module 'skelevo' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
