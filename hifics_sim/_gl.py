"""Select a headless OpenGL backend before anything imports mujoco."""

import os

# EGL renders without a display (Mesa llvmpipe on a CPU-only machine). A user's own choice wins.
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "egl":
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
