"""MuJoCo physics backend: a simulated quadrotor flies each discrete action of the grid task.

Importing this package does not import `mujoco` (nor does `import dronecoach`), but it picks
the headless OpenGL back end, which mujoco reads once when it is first imported: if
`MUJOCO_GL` is unset, "egl" when libEGL is installed (Debian `libegl1` + `libgl1-mesa-dri`),
else "osmesa" when libOSMesa is (Debian `libosmesa6`), else "disable" (simulation works,
rendering does not). An explicit `MUJOCO_GL` is kept; note that with mujoco 4.0 a value whose
library is missing (e.g. "osmesa" without libosmesa6) makes `import mujoco` itself fail.
"""

import ctypes.util
import os

# The disturbance levels of `physics.disturbance` by name (here so configs and the command
# line can name them without importing numba or mujoco).
WIND_LEVELS: tuple[str, ...] = ("calm", "breeze", "gusty")


def _default_gl() -> str:
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return "disable"


if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = _default_gl()
