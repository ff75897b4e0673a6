"""ecmp_viz.geometry"""
