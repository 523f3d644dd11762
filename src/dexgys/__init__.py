"""dexgys: language-guided dexterous grasping (Grasp as You Say, NeurIPS 2024, and beyond)."""

from dexgys._gl import choose_gl_backend

# MuJoCo reads MUJOCO_GL once, when first imported; headless machines need it set before that.
choose_gl_backend()

__version__ = "0.1.0"
