"""skelevo: force-based evolutionary learning of skeletal motion on MuJoCo.

An implementation of Calatayud, de la Vega-Hazas and Iglesias, "Force-Based Evolutionary
Computation Approach for Automatic Skeletal Motion Learning in Human Animation".
"""

import os

# MuJoCo picks its OpenGL backend when it is first imported; skelevo renders offscreen
# (no display needed), so EGL unless the user chose another backend.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
