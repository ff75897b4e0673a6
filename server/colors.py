"""The paper's colours, defined once in :mod:`ecmp_viz.colors` (Foxglove channels use them too)."""

from __future__ import annotations

from ecmp_viz.colors import *  # noqa: F403
from ecmp_viz.colors import RGB, SET_COLORS, SET_LABELS, hex_color  # noqa: F401 - re-exported
