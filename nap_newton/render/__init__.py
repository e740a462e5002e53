"""Video and GIF rendering of trajectories (MuJoCo's renderer, headless), and trajectory files.

Importing this package picks MuJoCo's GL backend (OSMesa without a display) before mujoco is imported by
anything else, because mujoco reads MUJOCO_GL only once.
"""

import contextlib as _contextlib
import sys as _sys

if "mujoco" not in _sys.modules:
    from nap_newton.render.renderer import RenderBackendError as _NoGL
    from nap_newton.render.renderer import configure_backend as _configure

    # Without its library (libOSMesa, libEGL) the backend is left unset: MUJOCO_GL=osmesa without libOSMesa
    # would break `import mujoco`, i.e. simulation too. The renderer raises its install hint when asked to render.
    with _contextlib.suppress(_NoGL):
        _configure()
