"""ecmp_viz.control"""
