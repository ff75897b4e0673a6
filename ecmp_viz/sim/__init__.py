"""ecmp_viz.sim: the only place that imports mujoco."""
