"""Video and GIF rendering of trajectories (MuJoCo's renderer, headless), and trajectory files.

Importing this package picks MuJoCo's GL backend (OSMesa without a display) before mujoco is imported by
anything else, because mujoco reads MUJOCO_GL only once.
"""

import os as _os

if "mujoco" not in __import__("sys").modules:
    _os.environ.setdefault("MUJOCO_GL", "glfw" if _os.environ.get("DISPLAY") else "osmesa")
    if _os.environ["MUJOCO_GL"] in ("osmesa", "egl"):
        _os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])
