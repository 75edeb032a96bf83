"""Whether MuJoCo's headless renderer works here (tests and the CLI use it to explain skips)."""

# Importing the package first sets the MUJOCO_GL default (see `dronecoach.physics`).

from __future__ import annotations

import os


def renderer_error() -> str | None:
    """None when an offscreen frame can be rendered, else why not (with what to install)."""
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        with mujoco.Renderer(model, 16, 16) as renderer:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
    except Exception as exc:  # every GL back end fails in its own way
        return (
            f"no headless OpenGL with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: {exc}; "
            "install Debian libegl1 + libgl1-mesa-dri (egl) or libosmesa6 (MUJOCO_GL=osmesa)"
        )
    return None
