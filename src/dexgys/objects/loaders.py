"""Loading real meshes: the OakInk shape layout (as DexGYSNet reads it) and any mesh file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from .asset import ObjectAsset
from .errors import ObjectError
from .generator import category_table, make_object, parse_object_id
from .io import META_DIR, REAL_DIR, REAL_META, VIRTUAL_DIR, VIRTUAL_META

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
# Household objects: anything outside this diagonal is almost surely in other units.
GENERIC_DIAGONAL = (0.01, 1.5)


def _read_mesh(path: Path) -> trimesh.Trimesh:
    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise ObjectError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise ObjectError(f"{path}: no triangle mesh found in file")
    return loaded


def _read_parts(path: Path, n_faces: int) -> tuple[list[str], np.ndarray, dict[str, str]]:
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ObjectError(f"{path}: cannot read part labels ({exc})") from exc
    for key in ("part_names", "face_part_ids"):
        if key not in doc:
            raise ObjectError(f"{path}: missing field {key!r}")
    names = [str(n) for n in doc["part_names"]]
    ids = np.asarray(doc["face_part_ids"], dtype=np.int64)
    if ids.shape != (n_faces,):
        raise ObjectError(f"{path}: field 'face_part_ids' has {ids.size} entries, mesh has {n_faces} faces")
    if ids.size and (ids.min() < 0 or ids.max() >= len(names)):
        raise ObjectError(f"{path}: field 'face_part_ids' must index 'part_names' (0..{len(names) - 1})")
    return names, ids, {str(k): str(v) for k, v in doc.get("part_labels", {}).items()}


def validate_mesh(mesh: trimesh.Trimesh, source: str, labels: np.ndarray | None = None
                  ) -> tuple[trimesh.Trimesh, np.ndarray | None, list[str]]:
    """Check a mesh and apply the documented repairs; returns (mesh, labels, repairs done).

    Errors: no faces, non-finite vertices, faces indexing missing vertices, not
    closed after repair, zero volume. Repairs (open meshes only, but for faces that
    repeat a vertex): merge duplicate vertices, drop zero-area faces, fill small holes (new faces take the nearest face's label),
    fix inconsistent winding/inverted orientation.
    """
    repairs: list[str] = []
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if len(f) == 0 or len(v) == 0:
        raise ObjectError(f"{source}: mesh is empty (0 faces)")
    if not np.isfinite(v).all():
        raise ObjectError(f"{source}: mesh has non-finite vertex coordinates "
                          f"({int((~np.isfinite(v)).any(1).sum())} vertices)")
    if f.min() < 0 or f.max() >= len(v):
        raise ObjectError(f"{source}: faces index vertices that do not exist")
    m = trimesh.Trimesh(v, f, process=False)
    if not m.is_watertight:
        # Only an open mesh is merged (STL and friends repeat vertices per face): merging a closed one can
        # fuse distinct vertices closer than trimesh's tolerance and open it (a generated bottle did).
        m.merge_vertices()
    same = (m.faces[:, 0] == m.faces[:, 1]) | (m.faces[:, 1] == m.faces[:, 2]) | (m.faces[:, 0] == m.faces[:, 2])
    good = ~same
    if not m.is_watertight:
        # Slivers of a closed mesh are part of its closed surface (dropping one opens it); only an open
        # mesh loses its zero-area faces before hole filling.
        good &= m.area_faces > 1e-14
    if not good.all():
        repairs.append(f"dropped {int((~good).sum())} degenerate faces")
        m = trimesh.Trimesh(m.vertices, m.faces[good], process=False)
        labels = None if labels is None else labels[good]
    if not good.any():
        raise ObjectError(f"{source}: every face is degenerate (zero area)")
    if not m.is_watertight:
        n0 = len(m.faces)
        centres0 = m.triangles_center.copy()
        trimesh.repair.fill_holes(m)
        if m.is_watertight:
            repairs.append(f"filled holes with {len(m.faces) - n0} faces")
            if labels is not None and len(m.faces) > n0:
                _, near = cKDTree(centres0).query(m.triangles_center[n0:])
                labels = np.concatenate([labels, labels[near]])
        else:
            raise ObjectError(f"{source}: mesh is not closed (watertight) and hole filling failed; "
                              "signed distance and simulation need a closed surface")
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        repairs.append("fixed face winding")
    if m.volume < 0:
        m.invert()
        repairs.append("inverted inside-out mesh")
    if abs(m.volume) < 1e-12:
        raise ObjectError(f"{source}: mesh encloses no volume")
    return m, labels, repairs


def _centre(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    lo, hi = mesh.bounds
    return trimesh.Trimesh(mesh.vertices - (lo + hi) / 2.0, mesh.faces, process=False)


def check_units(mesh: trimesh.Trimesh, source: str, category: str | None) -> None:
    """Raise if the size says the file is not in metres (suggesting the --scale to use)."""
    lo, hi = mesh.bounds
    diag = float(np.linalg.norm(hi - lo))
    table = category_table()
    if category in table:
        dlo, dhi = table[category]["diagonal"]
        lo_ok, hi_ok = dlo / 3.0, dhi * 3.0
        what = f"a {category}"
    else:
        lo_ok, hi_ok = GENERIC_DIAGONAL
        what = "a household object"
    if lo_ok <= diag <= hi_ok:
        return
    hint = ""
    for unit, s in (("millimetres", 0.001), ("centimetres", 0.01), ("inches", 0.0254), ("decimetres", 0.1)):
        if lo_ok <= diag * s <= hi_ok:
            hint = f"; it was probably made in {unit}: pass scale={s} (CLI --scale {s})"
            break
    raise ObjectError(f"{source}: bounding-box diagonal {diag:.4g} m is implausible for {what} "
                      f"(expected {lo_ok:.3g}-{hi_ok:.3g} m){hint}")


def load_mesh_file(path: str | Path, category: str | None = None, scale: float | None = None,
                   parts: str | Path | None = None, obj_id: str | None = None,
                   check_size: bool = True) -> ObjectAsset:
    """Load any mesh file as an ObjectAsset (metres, bbox-centred, validated)."""
    path = Path(path)
    if not path.is_file():
        raise ObjectError(f"{path}: no such mesh file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectError(f"{path}: unsupported mesh type {path.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
    raw = _read_mesh(path)
    if scale is not None:
        if not (np.isfinite(scale) and scale > 0):
            raise ObjectError(f"{path}: scale must be a positive number, got {scale!r}")
        raw = trimesh.Trimesh(np.asarray(raw.vertices) * float(scale), raw.faces, process=False)
    side = Path(parts) if parts is not None else path.with_name(f"{path.stem}_parts.json")
    names, labels, wording = ["body"], None, {}
    if parts is not None or side.is_file():
        names, labels, wording = _read_parts(side, len(raw.faces))
    mesh, labels, _ = validate_mesh(raw, str(path), labels)
    if check_size:
        check_units(mesh, str(path), category)
    if labels is None:
        labels = np.zeros(len(mesh.faces), dtype=np.int64)
    # Parts that lost all their faces to repairs are dropped, ids remapped.
    used = np.unique(labels)
    remap = np.full(len(names), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    names = [names[i] for i in used]
    return ObjectAsset(obj_id=obj_id or path.stem, category=category or "unknown", mesh=_centre(mesh),
                       part_names=names, face_part_ids=remap[labels], name=path.stem,
                       part_labels={n: wording[n] for n in names if n in wording}, source=str(path))


def _read_meta(root: Path) -> dict[str, tuple[dict[str, Any], bool]]:
    meta: dict[str, tuple[dict[str, Any], bool]] = {}
    found = False
    for fname, virtual in ((REAL_META, False), (VIRTUAL_META, True)):
        p = root / META_DIR / fname
        if not p.exists():
            continue
        found = True
        try:
            doc = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise ObjectError(f"{p}: not valid JSON ({exc})") from exc
        if not isinstance(doc, dict):
            raise ObjectError(f"{p}: expected an object mapping obj_id to records")
        for k, rec in doc.items():
            if not isinstance(rec, dict) or "name" not in rec:
                raise ObjectError(f"{p}: entry {k!r} has no field 'name'")
            meta[str(k)] = (rec, virtual)
    if not found:
        raise ObjectError(f"{root}: not an OakInk shape folder (no {META_DIR}/{REAL_META} "
                          f"or {META_DIR}/{VIRTUAL_META})")
    return meta


def oakink_ids(root: str | Path) -> list[str]:
    """All object ids listed in an OakInk shape folder's meta files."""
    return sorted(_read_meta(Path(root)))


def oakink_mesh_path(root: str | Path, obj_id: str) -> Path:
    """Resolve an obj_id (or name) to its align_ds mesh the way DexGYSNet does."""
    root = Path(root)
    meta = _read_meta(root)
    if obj_id not in meta:
        by_name = {rec["name"]: k for k, (rec, _) in meta.items()}
        if obj_id not in by_name:
            raise ObjectError(f"{root}: object id {obj_id!r} not in {META_DIR}/ meta files")
        obj_id = by_name[obj_id]
    rec, virtual = meta[obj_id]
    folder = root / (VIRTUAL_DIR if virtual else REAL_DIR) / rec["name"] / "align_ds"
    files = sorted(p for p in folder.glob("*") if p.suffix.lower() in (".obj", ".ply"))
    if not files:
        raise ObjectError(f"{folder}: no .obj/.ply mesh for object {obj_id!r}")
    if len(files) > 1:
        aligned = [p for p in files if "align" in p.name]
        if not aligned:
            raise ObjectError(f"{folder}: several meshes and none named '*align*': {[p.name for p in files]}")
        files = aligned
    return files[0]


def load_oakink(root: str | Path, obj_id: str, category: str | None = None) -> ObjectAsset:
    """Load one object of an OakInk shape folder: align_ds mesh, bbox-centred, no scaling."""
    root = Path(root)
    path = oakink_mesh_path(root, obj_id)
    meta = _read_meta(root)
    rec = meta.get(obj_id, (None, False))[0] or next(r for r, _ in meta.values() if r["name"] == obj_id)
    oid = obj_id if obj_id in meta else next(k for k, (r, _) in meta.items() if r["name"] == obj_id)
    cat = category or rec.get("category") or rec.get("cate_id")
    # DexGYSNet's grasps live in the file's frame minus the bbox centre, with no
    # rescaling: keep the size check off so a wrong-units file is not "fixed".
    asset = load_mesh_file(path, category=cat, obj_id=oid, check_size=False)
    asset.name = rec["name"]
    return asset


def load_object(path_or_id: str | Path, root: str | Path | None = None, category: str | None = None,
                scale: float | None = None, parts: str | Path | None = None) -> ObjectAsset:
    """Load an object from a procedural id/name, an id in an OakInk ``root``, or a mesh file."""
    key = str(path_or_id)
    if root is not None:
        return load_oakink(root, key, category)
    p = Path(key)
    if p.is_file():
        return load_mesh_file(p, category=category, scale=scale, parts=parts)
    if p.is_dir():
        if (p / META_DIR).is_dir():
            ids = oakink_ids(p)
            if len(ids) != 1:
                raise ObjectError(f"{p}: shape folder holds {len(ids)} objects; pass one id with root={p}")
            return load_oakink(p, ids[0], category)
        align = p / "align_ds" if (p / "align_ds").is_dir() else p
        files = sorted(f for f in align.iterdir() if f.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise ObjectError(f"{p}: no mesh file inside")
        return load_mesh_file(files[0], category=category, scale=scale, parts=parts)
    parsed = parse_object_id(key)
    if parsed is not None:
        return make_object(*parsed)
    raise ObjectError(f"{key!r} is neither a mesh file, a folder, nor a procedural id "
                      "(like 'mug_0003' or 'P000003')")
