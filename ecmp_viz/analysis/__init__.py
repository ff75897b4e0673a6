"""ecmp_viz.analysis: per-frame sets, limiting constraint and strategy phase of logged frames."""
