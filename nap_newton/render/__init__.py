"""Video and GIF rendering of trajectories (MuJoCo's renderer, headless), and trajectory files.

Importing this package picks MuJoCo's GL backend (OSMesa without a display) before mujoco is imported by
anything else, because mujoco reads MUJOCO_GL only once.
"""

import ctypes.util as _cutil
import os as _os

if "mujoco" not in __import__("sys").modules:
    _gl = _os.environ.get("MUJOCO_GL") or ("glfw" if _os.environ.get("DISPLAY") else "osmesa")
    # Only where the library exists: MUJOCO_GL=osmesa without libOSMesa breaks `import mujoco`, i.e. simulation
    # too. Without it the renderer raises its install hint when asked to render, and nothing else is affected.
    if _gl not in ("osmesa", "egl") or _cutil.find_library({"osmesa": "OSMesa", "egl": "EGL"}[_gl]):
        _os.environ.setdefault("MUJOCO_GL", _gl)
        if _gl in ("osmesa", "egl"):
            _os.environ.setdefault("PYOPENGL_PLATFORM", _gl)
