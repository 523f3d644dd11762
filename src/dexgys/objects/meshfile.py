"""Mesh bytes as dexgys writes them: the OBJ text and the vertices exactly as they read back from it."""

from __future__ import annotations

import numpy as np


def as_written(vertices: np.ndarray) -> np.ndarray:
    """Vertices [V, 3] exactly as they read back from `obj_bytes` (%.9g): a mesh and its written copy then
    agree bit for bit wherever that matters (the convex decomposition's input and cache key)."""
    flat = np.asarray(vertices, dtype=np.float64).ravel()
    return np.array([float(f"{x:.9g}") for x in flat], dtype=np.float64).reshape(-1, 3)


def obj_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Minimal Wavefront OBJ text (vertices and triangles only, %.9g) as bytes."""
    v = "\n".join(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(vertices, dtype=np.float64))
    f = "\n".join(f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, dtype=np.int64))
    return (v + "\n" + f + "\n").encode()
