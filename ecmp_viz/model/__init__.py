"""ecmp_viz.model"""
