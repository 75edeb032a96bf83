"""The four body-fixed 1 m proximity sensors of the grid drone."""

from __future__ import annotations

import math

from dronecoach.core.actions import SENSOR_NAMES, Heading
from dronecoach.core.grid import CELL_SIZE, GridMap

SENSOR_RANGE = 1.0


def proximity(
    grid: GridMap, x: int, y: int, heading: int, level: int | None = None
) -> dict[str, float]:
    """Distance in metres from the cell centre to the nearest wall or obstacle within range.

    Keys are "front", "right", "back", "left" relative to the heading; `math.inf` means
    nothing within `SENSOR_RANGE`. The arena's wall and a `W` wall cell are 0.5 m away, a pillar
    or piece of furniture in the next cell 0.6 m (its footprint is 0.8 m). The sensors are
    horizontal rays at the drone's altitude: at `level` they see only what fills that level
    (a table under a drone at 1.5 m is not seen); `level` None sees every obstacle.
    """
    readings = {}
    for offset, name in enumerate(SENSOR_NAMES):
        dx, dy = Heading((heading + offset) % 4).vector
        nx, ny = x + dx, y + dy
        if not grid.in_bounds(nx, ny):
            distance = CELL_SIZE / 2
        elif not grid.is_free(nx, ny, level):
            distance = CELL_SIZE - grid.kind_at(nx, ny).footprint / 2
        else:
            distance = math.inf
        readings[name] = distance if distance <= SENSOR_RANGE else math.inf
    return readings
