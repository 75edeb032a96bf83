"""MuJoCo physics backend: a simulated quadrotor flies each discrete action of the grid task.

Importing this package imports `mujoco`; `import dronecoach` does not. Headless rendering
needs an OpenGL back end chosen *before* mujoco is imported: this package defaults
`MUJOCO_GL` to "egl" (Mesa's EGL, Debian `libegl1` + `libgl1-mesa-dri`); set
`MUJOCO_GL=osmesa` (Debian `libosmesa6`) to use software OSMesa instead.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
