"""The paper's figures regenerated (``ecmp-viz figures``); see :mod:`ecmp_viz.figures.build`."""
