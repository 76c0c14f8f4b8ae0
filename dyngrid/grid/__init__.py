"""Grid maps and the ray-casting core."""

from dyngrid.grid.gridmap import GridMap  # noqa: F401
