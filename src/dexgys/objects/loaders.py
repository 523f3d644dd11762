"""Loading real meshes: the OakInk shape layout (as DexGYSNet reads it) and any mesh file."""

from __future__ import annotations

import io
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
# Text formats: a file of another kind (binary bytes) is refused before the parser guesses at its encoding.
TEXT_SUFFIXES = (".obj", ".off")
# Hand-graspable household objects when the category is unknown: a 1.36 m "toy" is a file in other units.
GENERIC_DIAGONAL = (0.015, 1.0)
# A known category accepts its ranges.toml diagonal widened this much each way (real objects vary more).
CATEGORY_SLACK = 3.0
UNITS = (("millimetres", 0.001), ("centimetres", 0.01), ("inches", 0.0254), ("decimetres", 0.1))
REPAIRS = ("auto", "hull", "none")
UP_AXES = ("x", "y", "z")
# Faces a loaded object keeps: denser meshes are simplified to this many (signed distance, CoACD and the
# simulator scale with it; 1.3M faces made a simulation hang), up to MAX_FACES, which is refused outright.
FACE_BUDGET = 100_000
MAX_FACES = 5_000_000
MAX_FILE_BYTES = 1 << 30
# Hole filling that would make up more than this share of a piece's surface is not a repair: the piece is a
# sheet (a flap, a single-sided plane), not the skin of a solid.
MAX_PATCH_RATIO = 0.75


def _read_mesh(path: Path) -> trimesh.Trimesh:
    size = path.stat().st_size
    if size == 0:
        raise ObjectError(f"{path}: mesh is empty (the file has 0 bytes)")
    if size > MAX_FILE_BYTES:
        raise ObjectError(
            f"{path}: the file has {size / 2**20:.0f} MiB; meshes over {MAX_FILE_BYTES >> 20} MiB "
            "are refused (simplify it first)"
        )
    source: Any = path
    suffix = path.suffix.lower()
    if suffix in TEXT_SUFFIXES:
        data = path.read_bytes()
        nul = data.find(b"\0")
        if nul >= 0:
            raise ObjectError(
                f"{path}: binary data (a NUL byte at offset {nul}) in a text {suffix} file; not a {suffix} mesh"
            )
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            # Comments in an old exporter's encoding (numbers are ASCII either way): handed over as UTF-8, else
            # trimesh guesses the encoding with a package that may be missing.
            source = io.BytesIO(data.decode("latin-1").encode("utf-8"))
    try:
        loaded = trimesh.load(source, file_type=suffix.lstrip("."), process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise ObjectError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise ObjectError(f"{path}: no triangle mesh found in file")
    return loaded


def _read_parts(path: Path, n_faces: int) -> tuple[list[str], np.ndarray, dict[str, str]]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ObjectError(f"{path}: cannot read part labels ({exc})") from exc
    if not isinstance(doc, dict):
        raise ObjectError(f"{path}: expected a JSON object with 'part_names' and 'face_part_ids'")
    for key in ("part_names", "face_part_ids"):
        if key not in doc:
            raise ObjectError(f"{path}: missing field {key!r}")
    if not isinstance(doc["part_names"], list) or not doc["part_names"]:
        raise ObjectError(f"{path}: field 'part_names' must be a non-empty list")
    names = [str(n) for n in doc["part_names"]]
    try:
        ids = np.asarray(doc["face_part_ids"], dtype=np.int64)
    except (TypeError, ValueError, OverflowError):
        raise ObjectError(f"{path}: field 'face_part_ids' must be a list of integers") from None
    if ids.shape != (n_faces,):
        raise ObjectError(f"{path}: field 'face_part_ids' has {ids.size} entries, mesh has {n_faces} faces")
    if ids.size and (ids.min() < 0 or ids.max() >= len(names)):
        raise ObjectError(f"{path}: field 'face_part_ids' must index 'part_names' (0..{len(names) - 1})")
    labels = doc.get("part_labels", {})
    if not isinstance(labels, dict):
        raise ObjectError(f"{path}: field 'part_labels' must be an object (part -> wording)")
    return names, ids, {str(k): str(v) for k, v in labels.items()}


def _nearest_labels(labels: np.ndarray | None, centres: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray | None:
    """Each face of `mesh` takes the label of the nearest old face centre (repairs renumber faces)."""
    if labels is None:
        return None
    _, near = cKDTree(centres).query(mesh.triangles_center)
    return labels[near]


def _holes(m: trimesh.Trimesh) -> tuple[int, int]:
    """(open boundary loops, open edges) of a mesh."""
    edges = m.edges_sorted
    if len(edges) == 0:
        return 0, 0
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    open_edges = uniq[counts == 1]
    if len(open_edges) == 0:
        return 0, 0
    loops = trimesh.graph.connected_components(open_edges, min_len=1)
    return len(loops), len(open_edges)


def _to_manifold(m: trimesh.Trimesh) -> Any:
    import manifold3d  # local: native libraries loaded only when a mesh needs repair

    man = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.asarray(m.vertices, dtype=np.float64), tri_verts=np.asarray(m.faces, dtype=np.uint64)
        )
    )
    if man.status() != manifold3d.Error.NoError:
        return None
    return man


def _from_manifold(man: Any) -> trimesh.Trimesh:
    out = man.to_mesh64()
    return trimesh.Trimesh(
        np.asarray(out.vert_properties, dtype=np.float64)[:, :3],
        np.asarray(out.tri_verts, dtype=np.int64),
        process=False,
    )


def _close_pieces(m: trimesh.Trimesh, source: str) -> tuple[trimesh.Trimesh, str]:
    """Close every open piece of `m` (pymeshfix) and join the pieces into one solid (manifold3d)."""
    import pymeshfix  # local: native libraries loaded only when a mesh needs repair

    loops, edges = _holes(m)
    pieces = m.split(only_watertight=False)
    closed: list[trimesh.Trimesh] = []
    fixed, added = 0, 0
    for piece in pieces:
        if piece.is_watertight and piece.is_winding_consistent:
            closed.append(piece)
            continue
        fix = pymeshfix.MeshFix(np.asarray(piece.vertices, dtype=np.float64), np.asarray(piece.faces, dtype=np.int32))
        fix.repair(joincomp=False, remove_smallest_components=False)
        out = trimesh.Trimesh(
            np.asarray(fix.points, dtype=np.float64), np.asarray(fix.faces, dtype=np.int64), process=False
        )
        area0 = float(piece.area)
        if len(out.faces) == 0 or not out.is_watertight or float(out.area) < 0.8 * area0:
            raise ObjectError(
                f"{source}: mesh is not closed ({loops} holes, {edges} open edges) and hole "
                "filling failed on one of its pieces; pass --repair hull (Python: repair='hull') "
                "to use its convex hull instead"
            )
        ratio = (float(out.area) - area0) / max(area0, 1e-30)
        if ratio > MAX_PATCH_RATIO:
            raise ObjectError(
                f"{source}: mesh is not closed ({loops} holes, {edges} open edges) and filling them "
                f"would make up {100 * ratio:.0f}% of a piece's surface: that piece is a sheet, not "
                "the skin of a solid; pass --repair hull (Python: repair='hull') to use the convex "
                "hull instead"
            )
        if out.volume < 0:
            out.invert()
        closed.append(out)
        fixed += 1
        added += max(0, len(out.faces) - len(piece.faces))
    text = (
        f"filled {loops} hole{'s' * (loops != 1)} in {fixed} open piece{'s' * (fixed != 1)} ({added} new faces, "
        "pymeshfix)"
    )
    if len(closed) == 1:
        return closed[0], text
    solids = [_to_manifold(c) for c in closed]
    if any(s is None for s in solids):
        raise ObjectError(
            f"{source}: mesh is in {len(closed)} pieces that could not be joined into one solid "
            "(one is not a valid closed surface after hole filling); pass --repair hull "
            "(Python: repair='hull') to use the convex hull instead"
        )
    import manifold3d  # local: as in _to_manifold

    union = _from_manifold(manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add))
    return union, f"{text}; joined {len(closed)} pieces into one solid (manifold3d)"


def _simplify(m: trimesh.Trimesh, source: str, budget: int) -> tuple[trimesh.Trimesh, str]:
    """`m` with at most `budget` faces (manifold3d's simplification at the smallest tolerance that gets there)."""
    n0 = len(m.faces)
    man = _to_manifold(m)
    if man is None:
        raise ObjectError(
            f"{source}: mesh has {n0} faces, over the budget of {budget}, and is not a clean "
            "closed surface that can be simplified; simplify it first (e.g. Blender's Decimate)"
        )
    diag = float(np.linalg.norm(m.bounds[1] - m.bounds[0]))
    tol = diag * 1e-5
    for _ in range(24):
        out = man.simplify(tol)
        if out.num_tri() <= budget:
            break
        tol *= 2.0
    else:
        raise ObjectError(f"{source}: mesh has {n0} faces and could not be simplified below {budget}")
    mesh = _from_manifold(out)
    return mesh, f"simplified from {n0} to {len(mesh.faces)} faces (manifold3d, tolerance {tol * 1000:.3g} mm)"


def validate_mesh(
    mesh: trimesh.Trimesh,
    source: str,
    labels: np.ndarray | None = None,
    repair: str = "auto",
    max_faces: int | None = FACE_BUDGET,
) -> tuple[trimesh.Trimesh, np.ndarray | None, list[str]]:
    """Check a mesh and apply the repairs `repair` allows; returns (mesh, labels, repairs done, one line each).

    Errors: no faces, non-finite vertices, faces indexing missing vertices, not closed after repair, zero
    volume, more than MAX_FACES faces. `repair`:
    "auto" merges duplicate vertices and drops zero-area faces of an open mesh, fills its holes (trimesh for
    one-triangle holes, else pymeshfix per open piece, refusing a piece that is a sheet), joins the pieces into
    one solid (manifold3d), fixes inconsistent winding and an inside-out orientation; "hull" replaces the mesh
    by its convex hull; "none" refuses any mesh that needs one of those repairs.
    A mesh over `max_faces` (None: no limit) is simplified to it. Repaired faces take the nearest old face's label.
    """
    if repair not in REPAIRS:
        raise ObjectError(f"{source}: repair must be one of {', '.join(REPAIRS)}, got {repair!r}")
    v, f = _checked_arrays(mesh, source)
    if repair == "hull":
        return _hull_of(v, f, labels, source)
    m = trimesh.Trimesh(v, f, process=False)
    if not m.is_watertight:
        # Only an open mesh is merged (STL and friends repeat vertices per face): merging a closed one can
        # fuse distinct vertices closer than trimesh's tolerance and open it (a generated bottle did).
        m.merge_vertices()
    repairs: list[str] = []
    m, labels = _drop_degenerate(m, labels, source, repairs)
    if not m.is_watertight:
        m, labels = _close(m, labels, source, repair, repairs)
    _orient(m, source, repairs)
    if repair == "none" and repairs:
        raise ObjectError(
            f"{source}: mesh needs repairs ({'; '.join(repairs)}) and repair is 'none'; pass "
            "--repair auto (Python: repair='auto') to accept them"
        )
    if max_faces is not None and len(m.faces) > max_faces:
        centres = m.triangles_center.copy()
        m, text = _simplify(m, source, max_faces)
        labels = _nearest_labels(labels, centres, m)
        repairs.append(text)
    return m, labels, repairs


def _checked_arrays(mesh: trimesh.Trimesh, source: str) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's vertices and faces, refused when empty, too large, non-finite or indexing missing vertices."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if len(f) == 0 or len(v) == 0:
        cloud = f" but {len(v)} vertices: a point cloud, not a surface" if len(v) else ""
        raise ObjectError(f"{source}: mesh is empty (0 faces{cloud})")
    if len(f) > MAX_FACES:
        raise ObjectError(
            f"{source}: mesh has {len(f)} faces, over the {MAX_FACES} dexgys reads; simplify it "
            f"first (it keeps at most {FACE_BUDGET})"
        )
    if not np.isfinite(v).all():
        raise ObjectError(
            f"{source}: mesh has non-finite vertex coordinates ({int((~np.isfinite(v)).any(1).sum())} vertices)"
        )
    if f.min() < 0 or f.max() >= len(v):
        raise ObjectError(f"{source}: faces index vertices that do not exist")
    return v, f


def _hull_of(
    v: np.ndarray, f: np.ndarray, labels: np.ndarray | None, source: str
) -> tuple[trimesh.Trimesh, np.ndarray | None, list[str]]:
    """repair="hull": the mesh's convex hull, its faces labelled by the nearest old face."""
    m = trimesh.Trimesh(v, f, process=False)
    hull = m.convex_hull
    if len(hull.faces) < 4 or abs(hull.volume) < 1e-12:
        raise ObjectError(f"{source}: mesh encloses no volume (it is flat), not even its convex hull")
    labels = _nearest_labels(labels, m.triangles_center, hull)
    return hull, labels, [f"replaced by its convex hull ({len(hull.faces)} faces; was {len(f)})"]


def _drop_degenerate(
    m: trimesh.Trimesh, labels: np.ndarray | None, source: str, repairs: list[str]
) -> tuple[trimesh.Trimesh, np.ndarray | None]:
    """Drop faces with a repeated vertex (and, of an open mesh, zero-area faces)."""
    same = (m.faces[:, 0] == m.faces[:, 1]) | (m.faces[:, 1] == m.faces[:, 2]) | (m.faces[:, 0] == m.faces[:, 2])
    good = ~same
    if not m.is_watertight:
        # Slivers of a closed mesh are part of its closed surface (dropping one opens it); only an open
        # mesh loses its zero-area faces before hole filling.
        good &= m.area_faces > 1e-14
    if not good.any():
        raise ObjectError(f"{source}: every face is degenerate (zero area)")
    if not good.all():
        repairs.append(f"dropped {int((~good).sum())} degenerate faces")
        m = trimesh.Trimesh(m.vertices, m.faces[good], process=False)
        labels = None if labels is None else labels[good]
    return m, labels


def _close(
    m: trimesh.Trimesh, labels: np.ndarray | None, source: str, repair: str, repairs: list[str]
) -> tuple[trimesh.Trimesh, np.ndarray | None]:
    """Close an open mesh: trimesh's small-hole filling, else pymeshfix per piece (refused under repair="none")."""
    loops, edges = _holes(m)
    if repair == "none":
        raise ObjectError(
            f"{source}: mesh is not closed (watertight): {loops} holes, {edges} open edges; "
            "signed distance and simulation need a closed surface; pass --repair auto (hole "
            "filling) or --repair hull (its convex hull) (Python: repair='auto' / 'hull')"
        )
    n0 = len(m.faces)
    centres0 = m.triangles_center.copy()
    trial = m.copy()
    trimesh.repair.fill_holes(trial)
    if trial.is_watertight:
        repairs.append(f"filled {loops} small hole{'s' * (loops != 1)} with {len(trial.faces) - n0} faces")
        if labels is not None and len(trial.faces) > n0:
            _, near = cKDTree(centres0).query(trial.triangles_center[n0:])
            labels = np.concatenate([labels, labels[near]])
        return trial, labels
    m, text = _close_pieces(m, source)
    repairs.append(text)
    return m, _nearest_labels(labels, centres0, m)


def _orient(m: trimesh.Trimesh, source: str, repairs: list[str]) -> None:
    """Make the winding consistent and the normals point outwards (in place); refuse a mesh with no volume."""
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        repairs.append("fixed face winding")
    if m.volume < 0:
        m.invert()
        repairs.append("inverted inside-out mesh")
    if abs(m.volume) < 1e-12:
        raise ObjectError(f"{source}: mesh encloses no volume")


def _centre(mesh: trimesh.Trimesh, bounds: np.ndarray | None = None) -> trimesh.Trimesh:
    lo, hi = mesh.bounds if bounds is None else bounds
    return trimesh.Trimesh(mesh.vertices - (lo + hi) / 2.0, mesh.faces, process=False)


def up_rotation(up: str) -> np.ndarray:
    """The rotation [3, 3] that turns the file's `up` axis into +z (right-handed; z: identity)."""
    if up == "z":
        return np.eye(3)
    if up == "y":  # +90 deg about x: y -> z, z -> -y
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    if up == "x":  # -90 deg about y: x -> z, z -> -x
        return np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    raise ObjectError(f"up must be one of {', '.join(UP_AXES)}, got {up!r}")


def size_range(category: str | None) -> tuple[float, float, float, float, float, str]:
    """(accepted lo, hi, typical, real lo, real hi, wording) of the bounding-box diagonal (m) of a category."""
    table = category_table()
    if category in table:
        dlo, dhi = (float(x) for x in table[category]["diagonal"])
        return dlo / CATEGORY_SLACK, dhi * CATEGORY_SLACK, float(np.sqrt(dlo * dhi)), dlo, dhi, f"a {category}"
    lo, hi = GENERIC_DIAGONAL
    return lo, hi, float(np.sqrt(lo * hi)), lo, hi, "a hand-graspable object"


def check_units(mesh: trimesh.Trimesh, source: str, category: str | None) -> None:
    """Raise if the size says the file is not in metres; the hint's scale comes from the category's size range."""
    lo, hi = mesh.bounds
    diag = float(np.linalg.norm(hi - lo))
    ok_lo, ok_hi, typical, real_lo, real_hi, what = size_range(category)
    if ok_lo <= diag <= ok_hi:
        return
    # The unit whose conversion lands nearest the category's typical size (in ratio), not the first that fits.
    fits = sorted((abs(np.log(diag * s / typical)), unit, s) for unit, s in UNITS if ok_lo <= diag * s <= ok_hi)
    if fits:
        _, unit, s = fits[0]
        hint = f"; it was probably made in {unit}: pass scale={s} (CLI --scale {s}), which makes it {diag * s:.3g} m"
    else:
        s = typical / diag
        hint = (
            f"; no common unit explains it: scale={s:.3g} (CLI --scale {s:.3g}) would make it the typical "
            f"{typical:.3g} m"
            if diag > 0
            else ""
        )
    known = f"those are {real_lo:.3g}-{real_hi:.3g} m across; " if (real_lo, real_hi) != (ok_lo, ok_hi) else ""
    raise ObjectError(
        f"{source}: bounding-box diagonal {diag:.4g} m is implausible for {what} ({known}accepted "
        f"{ok_lo:.3g}-{ok_hi:.3g} m){hint}"
    )


def load_mesh_file(
    path: str | Path,
    category: str | None = None,
    scale: float | None = None,
    parts: str | Path | None = None,
    obj_id: str | None = None,
    check_size: bool = True,
    repair: str = "auto",
    up: str = "z",
    keep_frame: bool = False,
) -> ObjectAsset:
    """Load any mesh file as an ObjectAsset (metres, z up, bbox-centred, validated; `asset.repairs` says what
    was repaired). `scale` multiplies the coordinates, `up` names the file's up axis, `repair` is
    validate_mesh's. `keep_frame` centres on the file's own bounding box even when a repair moved it
    (OakInk grasps live in that frame)."""
    path = Path(path)
    if not path.is_file():
        raise ObjectError(f"{path}: no such mesh file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectError(f"{path}: unsupported mesh type {path.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
    if up not in UP_AXES:
        raise ObjectError(f"{path}: up must be one of {', '.join(UP_AXES)}, got {up!r}")
    if scale is not None and not (
        isinstance(scale, (int, float)) and not isinstance(scale, bool) and np.isfinite(scale) and scale > 0
    ):
        raise ObjectError(f"{path}: scale must be a positive number, got {scale!r}")
    raw = _read_mesh(path)
    verts = np.asarray(raw.vertices, dtype=np.float64)
    if scale is not None:
        verts = verts * float(scale)
    if up != "z":
        verts = verts @ up_rotation(up).T
    raw = trimesh.Trimesh(verts, raw.faces, process=False)
    side = Path(parts) if parts is not None else path.with_name(f"{path.stem}_parts.json")
    names, labels = ["body"], None
    wording: dict[str, str] = {}
    if parts is not None or side.is_file():
        names, labels, wording = _read_parts(side, len(raw.faces))
    bounds = None
    if keep_frame and len(raw.faces) and np.isfinite(verts).all() and raw.faces.max() < len(verts):
        used_v = verts[np.unique(np.asarray(raw.faces))]
        bounds = np.stack([used_v.min(0), used_v.max(0)])
    mesh, labels, repairs = validate_mesh(raw, str(path), labels, repair=repair)
    if scale is not None and scale != 1:
        repairs.insert(0, f"scaled by {scale:g}")
    if up != "z":
        repairs.insert(0, f"turned {up} up to z up")
    if check_size:
        check_units(mesh, str(path), category)
    if labels is None:
        labels = np.zeros(len(mesh.faces), dtype=np.int64)
    # Parts that lost all their faces to repairs are dropped, ids remapped.
    used = np.unique(labels)
    remap = np.full(len(names), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    names = [names[i] for i in used]
    asset = ObjectAsset(
        obj_id=obj_id or path.stem,
        category=category or "unknown",
        mesh=_centre(mesh, bounds),
        part_names=names,
        face_part_ids=remap[labels],
        name=path.stem,
        part_labels={n: wording[n] for n in names if n in wording},
        source=str(path),
    )
    asset.repairs = repairs
    return asset


def read_meta(root: Path) -> dict[str, tuple[dict[str, Any], bool]]:
    """An OakInk shape folder's meta files: obj_id -> (its record, whether it is a virtual object)."""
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
        raise ObjectError(
            f"{root}: not an OakInk shape folder (no {META_DIR}/{REAL_META} or {META_DIR}/{VIRTUAL_META})"
        )
    return meta


def oakink_ids(root: str | Path) -> list[str]:
    """All object ids listed in an OakInk shape folder's meta files."""
    return sorted(read_meta(Path(root)))


def oakink_mesh_path(root: str | Path, obj_id: str) -> Path:
    """Resolve an obj_id (or name) to its align_ds mesh the way DexGYSNet does."""
    root = Path(root)
    meta = read_meta(root)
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


def load_oakink(root: str | Path, obj_id: str, category: str | None = None, repair: str = "auto") -> ObjectAsset:
    """Load one object of an OakInk shape folder: align_ds mesh, bbox-centred, no scaling."""
    root = Path(root)
    path = oakink_mesh_path(root, obj_id)
    meta = read_meta(root)
    rec = meta.get(obj_id, (None, False))[0] or next(r for r, _ in meta.values() if r["name"] == obj_id)
    oid = obj_id if obj_id in meta else next(k for k, (r, _) in meta.items() if r["name"] == obj_id)
    cat = category or rec.get("category") or rec.get("cate_id")
    # DexGYSNet's grasps live in the file's frame minus the bbox centre, with no
    # rescaling: keep the size check off so a wrong-units file is not "fixed" (callers check_units to refuse it),
    # and centre on the file's own box even where a repair or simplification moved a face.
    asset = load_mesh_file(
        path,
        category=cat if isinstance(cat, str) else None,
        obj_id=oid,
        check_size=False,
        repair=repair,
        keep_frame=True,
    )
    asset.name = rec["name"]
    return asset


def load_object(
    path_or_id: str | Path,
    root: str | Path | None = None,
    category: str | None = None,
    scale: float | None = None,
    parts: str | Path | None = None,
    repair: str | None = None,
    up: str | None = None,
) -> ObjectAsset:
    """Load an object from a procedural id/name, an id in an OakInk ``root``, or a mesh file.

    `scale`, `up` (the file's up axis) and `repair` (validate_mesh's; None: "auto") apply to mesh files only:
    an OakInk object keeps its file's frame (its grasps live there) and a procedural one is made in metres, z up,
    closed, so asking them of those is an error rather than silently ignored.
    """
    key = str(path_or_id)
    mesh_only = [n for n, v in (("scale", scale), ("up", up)) if v is not None]
    if root is not None:
        if mesh_only:
            raise ObjectError(
                f"{key!r} in {root}: {' and '.join(mesh_only)} apply to a mesh file; an OakInk "
                "object is used in its file's frame, where its grasps are"
            )
        return load_oakink(root, key, category, repair=repair or "auto")
    p = Path(key)
    if p.is_file():
        return load_mesh_file(p, category=category, scale=scale, parts=parts, repair=repair or "auto", up=up or "z")
    if p.is_dir():
        if (p / META_DIR).is_dir():
            if mesh_only:
                raise ObjectError(f"{p}: {' and '.join(mesh_only)} apply to a mesh file, not to a shape folder")
            ids = oakink_ids(p)
            if len(ids) != 1:
                raise ObjectError(f"{p}: shape folder holds {len(ids)} objects; pass one id with root={p}")
            return load_oakink(p, ids[0], category, repair=repair or "auto")
        align = p / "align_ds" if (p / "align_ds").is_dir() else p
        files = sorted(f for f in align.iterdir() if f.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise ObjectError(f"{p}: no mesh file inside")
        return load_mesh_file(
            files[0], category=category, scale=scale, parts=parts, repair=repair or "auto", up=up or "z"
        )
    parsed = parse_object_id(key)
    if parsed is not None:
        if mesh_only or repair is not None:
            given = mesh_only + (["repair"] if repair is not None else [])
            raise ObjectError(
                f"{key!r} is a procedural object (made in metres, z up, closed): "
                f"{' and '.join(given)} apply to mesh files only"
            )
        return make_object(*parsed)
    raise ObjectError(f"{key!r} is neither a mesh file, a folder, nor a procedural id (like 'mug_0003' or 'P000003')")
