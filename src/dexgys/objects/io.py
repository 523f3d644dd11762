"""Writing objects in the OakInk shape layout, atomically and byte-deterministically.

Layout (relative to the output root)::

    metaV2/object_id.json                       {obj_id: {"name": ..., "category": ...}}
    OakInkObjectsV2/<name>/align_ds/<name>.obj  mesh in metres, bbox-centred
    OakInkObjectsV2/<name>/align_ds/<name>_parts.json
        {"part_names": [...], "part_labels": {...}, "face_part_ids": [...]}
"""

from __future__ import annotations

from dexgys.atomic import write_bytes_atomic

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .asset import ObjectAsset

META_DIR = "metaV2"
REAL_META = "object_id.json"
VIRTUAL_META = "virtual_object_id.json"
REAL_DIR = "OakInkObjectsV2"
VIRTUAL_DIR = "OakInkVirtualObjectsV2"


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temp file in the same directory and os.replace."""
    write_bytes_atomic(path, data)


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


def parts_json(asset: ObjectAsset) -> bytes:
    """The per-face part label side file of an asset."""
    doc = {"part_names": list(asset.part_names),
           "part_labels": {p: asset.part_labels[p] for p in asset.part_names},
           "face_part_ids": [int(i) for i in asset.face_part_ids]}
    return json.dumps(doc, separators=(",", ":")).encode()


def write_object(asset: ObjectAsset, root: str | Path, virtual: bool = False) -> Path:
    """Write one object's mesh and part file under ``root``; returns the mesh path."""
    folder = Path(root) / (VIRTUAL_DIR if virtual else REAL_DIR) / asset.name / "align_ds"
    mesh_path = folder / f"{asset.name}.obj"
    atomic_write_bytes(mesh_path, obj_bytes(asset.mesh.vertices, asset.mesh.faces))
    atomic_write_bytes(folder / f"{asset.name}_parts.json", parts_json(asset))
    return mesh_path


def write_dataset(assets: Iterable[ObjectAsset], root: str | Path) -> Path:
    """Write objects plus ``metaV2/object_id.json`` (merged with any existing entries)."""
    root = Path(root)
    meta_path = root / META_DIR / REAL_META
    meta: dict[str, dict[str, str]] = {}
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
    for a in assets:
        write_object(a, root)
        meta[a.obj_id] = {"name": a.name, "category": a.category}
    meta = dict(sorted(meta.items()))
    atomic_write_bytes(meta_path, (json.dumps(meta, indent=1) + "\n").encode())
    return root
