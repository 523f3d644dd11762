"""dexgys: language-guided dexterous grasping (Grasp as You Say, NeurIPS 2024, and beyond)."""

from dexgys._gl import choose_gl_backend

# MuJoCo reads MUJOCO_GL once, when first imported; headless machines need it set before that.
choose_gl_backend()

__version__ = "0.1.0"


def __getattr__(name: str):
    """Lazy top-level names (`from dexgys import Generator`): torch loads only when they are used."""
    if name in ("Generator", "GraspResult"):
        from dexgys.inference import generator  # local: `import dexgys` stays light (no torch)

        return getattr(generator, name)
    raise AttributeError(f"module 'dexgys' has no attribute {name!r}")
