"""Procedural, part-annotated household objects: one deterministic instance per (category, seed)."""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np
import trimesh

from dexgys.config import from_dict, parse_toml

from .asset import ObjectAsset
from .categories import BUILDERS
from .errors import ObjectError
from .meshfile import as_written

RANGES_FILE = "dexgys/objects/ranges.toml"


@dataclass(frozen=True)
class CategoryRanges:
    """One category's table in ranges.toml (checked on reading; `category_table` hands out the plain tables)."""

    diagonal: tuple[float, float]
    parts: dict[str, str]
    params: dict[str, tuple[float, float]]


@lru_cache(maxsize=1)
def category_table() -> dict[str, dict]:
    """Parameter ranges, diagonal range and part wording per category (from ranges.toml)."""
    text = resources.files("dexgys.objects").joinpath("ranges.toml").read_text()
    table = parse_toml(text, RANGES_FILE, ObjectError)
    for category, spec in table.items():
        from_dict(CategoryRanges, spec, source=RANGES_FILE, name=category, error=ObjectError)
    missing = set(table) ^ set(BUILDERS)
    if missing:
        raise RuntimeError(f"ranges.toml and builders disagree on categories: {sorted(missing)}")
    return table


def categories() -> list[str]:
    """Names of the procedural categories, in their fixed order."""
    return list(category_table())


def object_name(category: str, seed: int) -> str:
    """Folder name of a procedural instance, e.g. ``mug_0007``."""
    return f"{category}_{seed:04d}"


def object_id(category: str, seed: int) -> str:
    """Stable OakInk-like id of a procedural instance: ``P`` + category index (2) + seed (4+)."""
    return f"P{categories().index(category):02d}{seed:04d}"


def parse_object_id(obj_id: str) -> tuple[str, int] | None:
    """(category, seed) of a procedural id or name, or None if it is not one."""
    cats = categories()
    if obj_id.startswith("P") and obj_id[1:].isdigit() and len(obj_id) >= 7:
        idx = int(obj_id[1:3])
        if idx < len(cats):
            return cats[idx], int(obj_id[3:])
    cat, _, seed = obj_id.rpartition("_")
    if cat in cats and seed.isdigit():
        return cat, int(seed)
    return None


def sample_params(category: str, seed: int) -> dict[str, float]:
    """Draw one instance's parameters uniformly from the category's ranges."""
    spec = category_table()[category]["params"]
    # Seeding by (category hash, seed) keeps categories independent of each other.
    rng = np.random.default_rng([zlib.crc32(category.encode()), int(seed)])
    return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in spec.items()}


def make_object(category: str, seed: int = 0) -> ObjectAsset:
    """Build the procedural instance (category, seed): watertight, bbox-centred, part-labelled."""
    if category not in BUILDERS:
        raise ObjectError(f"unknown category {category!r}; known: {', '.join(categories())}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ObjectError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    spec = category_table()[category]
    params = sample_params(category, seed)
    mesh, names, labels = BUILDERS[category](params).to_mesh()
    lo, hi = mesh.bounds
    # Vertices exactly as an OBJ file stores them: a generated object and its written copy are then the same
    # object bit for bit (signed distances, samples, convex pieces and simulations agree).
    verts = as_written(mesh.vertices - (lo + hi) / 2.0)
    mesh = trimesh.Trimesh(verts, mesh.faces, process=False)
    if not (mesh.is_watertight and mesh.is_volume):
        raise RuntimeError(f"{category} seed {seed}: builder produced a non-watertight mesh")
    diag = float(np.linalg.norm(hi - lo))
    dlo, dhi = spec["diagonal"]
    if not dlo <= diag <= dhi:
        raise RuntimeError(
            f"{category} seed {seed}: bbox diagonal {diag:.3f} m outside the written range [{dlo}, {dhi}]"
        )
    wording = spec.get("parts", {})
    return ObjectAsset(
        obj_id=object_id(category, seed),
        category=category,
        mesh=mesh,
        part_names=names,
        face_part_ids=labels,
        name=object_name(category, seed),
        part_labels={p: wording.get(p, p.replace("_", " ")) for p in names},
        source="procedural",
        params=params,
    )
