"""Convex decomposition for simulation (CoACD), cached on disk per mesh and settings."""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import platformdirs
import trimesh

from dexgys.atomic import write_bytes_atomic

from .meshfile import as_written

DEFAULTS = {
    "threshold": 0.05,
    "max_convex_hull": 24,
    "preprocess_mode": "off",
    "resolution": 2000,
    "mcts_iterations": 40,
    "mcts_nodes": 20,
    "mcts_max_depth": 2,
    "seed": 0,
}


def default_cache_dir() -> Path:
    """Per-user cache folder for decompositions."""
    return Path(platformdirs.user_cache_dir("dexgys")) / "coacd"


def mesh_key(vertices: np.ndarray, faces: np.ndarray, settings: dict) -> str:
    """Content hash of the mesh geometry and the CoACD settings."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(json.dumps(settings, sort_keys=True).encode())
    return h.hexdigest()[:32]


def cache_path(mesh: trimesh.Trimesh, cache_dir: str | Path | None = None, **settings: float | int | str) -> Path:
    """The file `convex_decomposition` keeps this mesh's pieces in (it exists once they were computed)."""
    cfg = {**DEFAULTS, **settings}
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    verts, faces = as_written(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)
    return cache / f"{mesh_key(verts, faces, cfg)}.npz"


def is_cached(mesh: trimesh.Trimesh, cache_dir: str | Path | None = None, **settings: float | int | str) -> bool:
    """Whether this mesh's decomposition with these settings is on disk already (no CoACD run needed)."""
    return cache_path(mesh, cache_dir, **settings).exists()


def convex_decomposition(
    mesh: trimesh.Trimesh, cache_dir: str | Path | None = None, **settings: float | int | str
) -> list[trimesh.Trimesh]:
    """Approximate convex decomposition (keeps holes such as a mug's handle), cached by content."""
    import coacd  # a native library: loaded only when a decomposition is computed, not on every cache hit

    cfg = {**DEFAULTS, **settings}
    unknown = set(cfg) - set(DEFAULTS)
    if unknown:
        raise TypeError(f"unknown CoACD settings: {sorted(unknown)}")
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    # CoACD's result depends on the last bits of its input: key and decompose the vertices as an OBJ file stores
    # them, so that an object and the same object loaded back from its file get the same pieces (and verdicts).
    verts, faces = as_written(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)
    path = cache / f"{mesh_key(verts, faces, cfg)}.npz"
    if path.exists():
        with np.load(path) as z:
            n = int(z["count"])
            return [trimesh.Trimesh(z[f"v{i}"], z[f"f{i}"], process=False) for i in range(n)]
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(verts, faces), **cfg)
    hulls = [trimesh.Trimesh(np.asarray(v), np.asarray(f), process=False) for v, f in parts]
    # Order pieces deterministically (CoACD's output order is an implementation detail).
    hulls.sort(key=lambda m: tuple(np.round(m.centroid, 6)))
    buf = io.BytesIO()
    arrays: dict[str, Any] = {"count": np.array(len(hulls))}
    for i, m in enumerate(hulls):
        arrays[f"v{i}"], arrays[f"f{i}"] = np.asarray(m.vertices), np.asarray(m.faces)
    np.savez(buf, **arrays)
    write_bytes_atomic(path, buf.getvalue())
    return hulls
