"""The analysis pipeline: logs in (through :mod:`loaders`), results out.

- :mod:`ecmp_viz.pipeline.analyze`: one log → summary.json, analysis.mcap, report.html;
- :mod:`ecmp_viz.pipeline.batch` (+ ``batch_report``): many logs, locally or on Ray;
- :mod:`ecmp_viz.pipeline.commands`: the ``ecmp-viz analyze`` glue over both;
- :mod:`ecmp_viz.pipeline.sim_log`: a simulation's records → an MCAP log (imports MuJoCo);
- :mod:`ecmp_viz.pipeline.demo`: regenerates the bundled demo logs
  (``python -m ecmp_viz.pipeline.demo``).

A layer above :mod:`loaders` (the log format and importers) and below ``server/`` and
``ecmp_viz.cli``; the rest of ``ecmp_viz`` never imports it (pyproject.toml's
import-linter contract).
"""
