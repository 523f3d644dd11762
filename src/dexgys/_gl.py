"""Pick MuJoCo's offscreen OpenGL backend before mujoco is first imported."""

from __future__ import annotations

import ctypes.util
import os


def choose_gl_backend() -> None:
    """Set MUJOCO_GL (and PyOpenGL's platform) unless the user chose one: OSMesa if present, else EGL."""
    if os.environ.get("MUJOCO_GL"):
        return
    if os.environ.get("DISPLAY"):
        return  # a real display: MuJoCo's default (GLFW) works
    backend = "osmesa" if ctypes.util.find_library("OSMesa") else "egl"
    os.environ["MUJOCO_GL"] = backend
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
