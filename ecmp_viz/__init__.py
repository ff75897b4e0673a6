"""ecmp-viz: feasible eCMP sets and push recovery for humanoid balance.

The package implements the geometry and control of Schuller et al.,
"Grounding the Three-Dimensional Divergent Component of Motion". Importing it
never imports viser or mujoco (those live in ``server/`` and ``ecmp_viz.sim``).
"""

__version__ = "0.1.0"
