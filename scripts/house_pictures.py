"""The house's pictures for the README: MuJoCo's view (MUJOCO_GL=egl) and the top-down map.

    .venv/bin/python scripts/house_pictures.py docs
writes docs/house-mujoco.png (the MJCF model of `GridMap.boxes`, the drone at the start) and
docs/house-map.png (walls, furniture with their heights in metres, the shortest flown way).
"""

from __future__ import annotations

import sys
from collections import deque
from pathlib import Path

import numpy as np

from dronecoach.core.actions import Heading
from dronecoach.core.grid import LEVELS, load_scenario
from dronecoach.core.transitions import build_table


def shortest_way(table) -> list[tuple[float, float, float]]:
    """Positions (x, y, altitude) of a shortest action sequence from the start to the exit."""
    prev = {table.start_state: None}
    queue = deque([table.start_state])
    end = None
    while queue:
        s = queue.popleft()
        if table.terminal[s]:
            end = s
            break
        for n in table.next_state[s]:
            if int(n) not in prev:
                prev[int(n)] = s
                queue.append(int(n))
    path = []
    while end is not None:
        x, y, _ = table.pose(end)
        path.append((x + 0.5, y + 0.5, LEVELS[table.level(end)]))
        end = prev[end]
    return path[::-1]


def main(out: Path) -> None:
    import mujoco

    from dronecoach.physics.executor import ActionFlyer
    from dronecoach.physics.media import plot_trajectory

    grid = load_scenario("house")
    table = build_table(grid)
    way = np.array(shortest_way(table))
    plot_trajectory(
        grid,
        way,
        out / "house-map.png",
        title="house: walls, furniture (heights in m), a shortest way to the window",
    )
    flyer = ActionFlyer(grid)
    flyer.place(*grid.start, heading=Heading.N, level=1)
    model, data = flyer.model, flyer.data
    model.vis.global_.offwidth, model.vis.global_.offheight = 960, 720
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (grid.width / 2, grid.height / 2, 0.5)
    cam.distance, cam.azimuth, cam.elevation = 15.5, -62.0, -48.0
    with mujoco.Renderer(model, 720, 960) as renderer:
        renderer.update_scene(data, cam)
        img = renderer.render()
    import imageio.v3 as iio

    iio.imwrite(out / "house-mujoco.png", img)
    print(
        f"wrote {out / 'house-map.png'} and {out / 'house-mujoco.png'}; way of {len(way) - 1} steps"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "docs"))
