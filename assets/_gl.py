"""Select a headless OpenGL backend before anything imports mujoco: the one place that sets ``MUJOCO_GL``.

``assets/__init__.py`` imports this module before anything else (its catalog imports mujoco), so
importing ``assets`` or any package above it (``hifics_sim`` included) selects the backend in time.
"""

import os
import sys

# When mujoco was imported first, its GL backend is already fixed; the renderer says so on failure.
MUJOCO_IMPORTED_FIRST = "mujoco" in sys.modules and "MUJOCO_GL" not in os.environ

# EGL renders without a display (Mesa llvmpipe on a CPU-only machine). A user's own choice wins.
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "egl":
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
