"""Writing objects in the OakInk shape layout, atomically and byte-deterministically.

Layout (relative to the output root)::

    metaV2/object_id.json                       {obj_id: {"name": ..., "category": ...}}
    OakInkObjectsV2/<name>/align_ds/<name>.obj  mesh in metres, bbox-centred
    OakInkObjectsV2/<name>/align_ds/<name>_parts.json
        {"part_names": [...], "part_labels": {...}, "face_part_ids": [...]}
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from dexgys.atomic import write_bytes_atomic

from .asset import ObjectAsset
from .meshfile import obj_bytes

META_DIR = "metaV2"
REAL_META = "object_id.json"
VIRTUAL_META = "virtual_object_id.json"
REAL_DIR = "OakInkObjectsV2"
VIRTUAL_DIR = "OakInkVirtualObjectsV2"


def parts_json(asset: ObjectAsset) -> bytes:
    """The per-face part label side file of an asset."""
    doc = {
        "part_names": list(asset.part_names),
        "part_labels": {p: asset.part_labels[p] for p in asset.part_names},
        "face_part_ids": [int(i) for i in asset.face_part_ids],
    }
    return json.dumps(doc, separators=(",", ":")).encode()


def write_object(asset: ObjectAsset, root: str | Path, virtual: bool = False) -> Path:
    """Write one object's mesh and part file under ``root``; returns the mesh path."""
    folder = Path(root) / (VIRTUAL_DIR if virtual else REAL_DIR) / asset.name / "align_ds"
    mesh_path = folder / f"{asset.name}.obj"
    write_bytes_atomic(mesh_path, obj_bytes(asset.mesh.vertices, asset.mesh.faces))
    write_bytes_atomic(folder / f"{asset.name}_parts.json", parts_json(asset))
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
    write_bytes_atomic(meta_path, (json.dumps(meta, indent=1) + "\n").encode())
    return root
