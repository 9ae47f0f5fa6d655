"""FM² planning: grids over terrain, the Fast Marching Square planner, formations and metrics.

Pure computation on numpy, scipy and scikit-fmm: no asyncio, no sockets, no printing.
Everything is in grid indices or local ENU metres (x east, y north, z up).
"""

from planner.errors import PlanningError

__all__ = ["PlanningError"]
