"""Single-view observations: the part of an object's surface one depth camera sees, and point-cloud files.

`single_view_sample` samples the surface, keeps the points a camera at `camera` sees (facing it, and nearest it
in a coarse depth buffer, or with no face on the straight line to it: ray casting), and returns `n` of them. `random_camera`
draws a camera position on a sphere around the object (seeded). `read_points` reads a cloud from a .npy (N x 3),
.ply (vertices of a point cloud or mesh) or .pcd file (ASCII or binary, fields x y z), in metres.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from dexgys.errors import DexgysError

MIN_POINTS = 16  # fewer points than this is no observation of an object
MAX_POINTS = 2_000_000


class PointsError(DexgysError, ValueError):
    """A point-cloud file cannot be read, or a camera sees nothing of the object."""


def random_camera(
    asset: Any, rng: np.random.Generator, distance: float = 3.0, min_elevation: float = -20.0
) -> np.ndarray:
    """A camera position `distance` bounding-box diagonals from the object's centre, direction uniform on the
    sphere above `min_elevation` degrees (a camera seldom looks from below the table)."""
    lo, hi = asset.mesh.bounds
    centre = 0.5 * (lo + hi)
    while True:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        if np.degrees(np.arcsin(d[2])) >= min_elevation:
            return centre + distance * asset.bbox_diagonal * d


def _zbuffer_visible(pts: np.ndarray, camera: np.ndarray, lookat: np.ndarray) -> np.ndarray:
    """Which points are nearest the camera in their pixel (a point-splat depth buffer); a bool mask."""
    f = lookat - camera
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    v = pts - camera
    z = v @ f
    x, y = (v @ r) / z, (v @ u) / z
    side = max(8, int(np.sqrt(len(pts) / 6.0)))  # a few front points in every pixel: no holes to see through
    span = max(float(np.abs(x).max()), float(np.abs(y).max()), 1e-9)
    ix = np.clip(((x / span + 1) * 0.5 * side).astype(int), 0, side - 1)
    iy = np.clip(((y / span + 1) * 0.5 * side).astype(int), 0, side - 1)
    pix = iy * side + ix
    near = np.full(side * side, np.inf)
    np.minimum.at(near, pix, z)
    # Within one pixel's depth of the nearest: the surface there, not a face behind it.
    tol = 2.0 * span * float(np.median(z)) / side
    return z <= near[pix] + tol


def single_view_sample(
    asset: Any,
    camera: np.ndarray,
    n: int,
    seed: int | np.random.Generator = 0,
    method: str = "zbuffer",
    oversample: int = 4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points [n, 3], normals [n, 3], part ids [n]) of the surface visible from `camera` (m, object frame).

    `method` "zbuffer" keeps the points nearest the camera in each pixel of a coarse depth buffer (milliseconds,
    for training); "rays" casts a ray from each point to the camera (exact, seconds). Both first drop the points
    whose surface faces away. Seeded.
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    pts, nrm, part = asset.sample_points(max(n * oversample, 1024), rng)
    pts, nrm = pts.astype(np.float64), nrm.astype(np.float64)
    camera = np.asarray(camera, dtype=np.float64)
    to_cam = camera - pts
    dirs = to_cam / np.linalg.norm(to_cam, axis=1)[:, None]
    keep = (nrm * dirs).sum(1) > 1e-3
    if method == "zbuffer":
        if keep.any():
            lo, hi = asset.mesh.bounds
            idx = np.nonzero(keep)[0]
            keep[idx[~_zbuffer_visible(pts[idx], camera, 0.5 * (lo + hi))]] = False
    elif method == "rays":
        idx = np.nonzero(keep)[0]
        if len(idx):
            eps = 1e-5 * max(asset.bbox_diagonal, 1e-3)
            hit = trimesh.ray.ray_triangle.RayMeshIntersector(asset.mesh)
            keep[idx[hit.intersects_any(pts[idx] + eps * dirs[idx], dirs[idx])]] = False
    else:
        raise ValueError(f"method must be 'zbuffer' or 'rays', got {method!r}")
    idx = np.nonzero(keep)[0]
    if len(idx) < MIN_POINTS:
        raise PointsError(
            f"object {asset.obj_id}: a camera at {np.round(camera, 3).tolist()} sees {len(idx)} surface points"
        )
    pick = idx[rng.choice(len(idx), size=n, replace=len(idx) < n)]
    return pts[pick].astype(np.float32), nrm[pick].astype(np.float32), np.asarray(part)[pick]


def single_view_points(
    asset: Any, camera: np.ndarray, n: int, seed: int | np.random.Generator = 0, method: str = "zbuffer"
) -> np.ndarray:
    """`n` points [n, 3] of the object's surface visible from `camera` (m, object frame); seeded."""
    return single_view_sample(asset, camera, n, seed, method)[0]


def _read_pcd(path: Path) -> np.ndarray:
    """x, y, z of a PCD file (ASCII or binary; binary_compressed is refused)."""
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    pos = 0
    while pos < len(raw):
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end
        text = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not text or text.startswith("#"):
            continue
        key, *vals = text.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    offset = pos
    for key in ("FIELDS", "SIZE", "TYPE", "POINTS", "DATA"):
        if key not in header:
            raise PointsError(f"{path}: not a PCD file (its header has no {key})")
    fields = header["FIELDS"]
    if not {"x", "y", "z"} <= set(fields):
        raise PointsError(f"{path}: PCD fields {fields} lack x, y or z")
    count = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
    npts = int(header["POINTS"][0])
    kind = header["DATA"][0].lower()
    if kind == "ascii":
        rows = [r.split() for r in raw[offset:].decode("ascii", "replace").splitlines() if r.strip()]
        cols = np.cumsum([0] + count)
        try:
            arr = np.array([[float(r[cols[fields.index(a)]]) for a in "xyz"] for r in rows[:npts]])
        except (ValueError, IndexError):
            raise PointsError(f"{path}: PCD ASCII rows do not hold {len(fields)} numbers each") from None
        return arr
    if kind != "binary":
        raise PointsError(f"{path}: PCD DATA {kind} is not read (save it as ascii or binary)")
    codes = {
        ("F", 4): "<f4",
        ("F", 8): "<f8",
        ("I", 1): "<i1",
        ("I", 2): "<i2",
        ("I", 4): "<i4",
        ("U", 1): "<u1",
        ("U", 2): "<u2",
        ("U", 4): "<u4",
    }
    try:
        dtype = np.dtype(
            [(f, codes[(t.upper(), int(s))], (c,)) for f, s, t, c in zip(fields, header["SIZE"], header["TYPE"], count)]
        )
    except KeyError:
        raise PointsError(f"{path}: PCD field types {header['TYPE']} / sizes {header['SIZE']} are not read") from None
    body = raw[offset : offset + npts * dtype.itemsize]
    if len(body) < npts * dtype.itemsize:
        raise PointsError(f"{path}: PCD body holds fewer than its {npts} points")
    data = np.frombuffer(body, dtype=dtype, count=npts)
    return np.stack([data[a][:, 0] for a in "xyz"], axis=1).astype(np.float64)


def read_points(path: Path) -> np.ndarray:
    """A point cloud [N, 3] (float32, metres) from .npy, .ply or .pcd; PointsError naming the file and fault."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            arr = np.load(path, allow_pickle=False)
        elif suffix == ".ply":
            geom = trimesh.load(path, process=False)
            arr = np.asarray(getattr(geom, "vertices", np.zeros((0, 3))))
        elif suffix == ".pcd":
            arr = _read_pcd(path)
        else:
            raise PointsError(f"{path}: expected a .npy, .ply or .pcd point cloud, got {suffix or 'no suffix'!r}")
    except PointsError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise PointsError(f"{path}: cannot be read as a {suffix} point cloud ({exc})") from None
    arr = np.asarray(arr)
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.issubdtype(arr.dtype, np.number):
        raise PointsError(f"{path}: expected N x 3 numbers (x, y, z), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise PointsError(f"{path}: holds non-finite coordinates (nan or inf); drop invalid depth pixels first")
    if not MIN_POINTS <= len(arr) <= MAX_POINTS:
        raise PointsError(f"{path}: {len(arr)} points; expected {MIN_POINTS} to {MAX_POINTS}")
    return arr.astype(np.float32)
