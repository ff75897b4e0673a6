"""ecmp_viz.analysis"""
