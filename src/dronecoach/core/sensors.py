"""The four body-fixed 1 m proximity sensors of the grid drone."""

from __future__ import annotations

import math

from dronecoach.core.actions import SENSOR_NAMES, Heading
from dronecoach.core.grid import CELL_SIZE, PILLAR_DIAMETER, GridMap

SENSOR_RANGE = 1.0


def proximity(grid: GridMap, x: int, y: int, heading: int) -> dict[str, float]:
    """Distance in metres from the cell centre to the nearest wall or pillar within range.

    Keys are "front", "right", "back", "left" relative to the heading; `math.inf` means
    nothing within `SENSOR_RANGE`. A wall is 0.5 m away, a pillar in the next cell 0.6 m.
    """
    readings = {}
    for offset, name in enumerate(SENSOR_NAMES):
        dx, dy = Heading((heading + offset) % 4).vector
        nx, ny = x + dx, y + dy
        if not grid.in_bounds(nx, ny):
            distance = CELL_SIZE / 2
        elif (nx, ny) in grid.pillars:
            distance = CELL_SIZE - PILLAR_DIAMETER / 2
        else:
            distance = math.inf
        readings[name] = distance if distance <= SENSOR_RANGE else math.inf
    return readings
