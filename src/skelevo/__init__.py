"""skelevo: force-based evolutionary learning of skeletal motion on MuJoCo.

An implementation of Calatayud, de la Vega-Hazas and Iglesias, "Force-Based Evolutionary
Computation Approach for Automatic Skeletal Motion Learning in Human Animation".
"""

__version__ = "0.1.0"
