"""Signed distance and normals of a closed triangle mesh for batches of points (torch, any device).

Design: a dense grid of signed distances over the padded bounding box (sign by
ray parity along z and x, pseudo-normal test where they disagree; distance to
the closest face, found from a KD-tree of surface samples and improved by
closest-face propagation between grid neighbours), read by trilinear
interpolation. Cells where trilinear interpolation misses the exact value at
the cell centre, and their neighbours, and cells at the surface, carry the list
of every face that can be closest to any point of the cell (all faces within
d(centre) + 2 half-diagonals of the centre, found block -> brick -> cell with
exact distances), sorted by distance from the centre; there the query is exact
and reads only the prefix that can hold its closest face (the faces within
u + |p - centre| of the centre, u the distance to the centre's closest face).
d has a hand-written first derivative (the unit vector to the closest point, or
the gradient of the trilinear cell); normals carry no gradient. Points outside
the grid get the grid value at the clamped point plus the distance to the grid.
Sign convention: negative inside, positive outside.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

from .errors import ObjectError

# Region codes of the closest feature (closest_point_on_triangle, closest_on_faces); index the pseudo-normal table.
FACE, VA, VB, VC, EAB, EBC, ECA = range(7)


def _dot(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return (x * y).sum(-1)


def closest_point_on_triangle(
    p: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Closest point on triangles (a, b, c) to p, all [..., 3]; returns (q, region code)."""
    # Voronoi-region classification (Ericson, Real-Time Collision Detection, 5.1.5).
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    tiny = torch.finfo(p.dtype).tiny
    denom = va + vb + vc
    denom = torch.where(denom.abs() > tiny, denom, torch.full_like(denom, tiny))
    v, w = vb / denom, vc / denom
    q = a + ab * v[..., None] + ac * w[..., None]
    region = torch.full(p.shape[:-1], FACE, dtype=torch.int64, device=p.device)

    def put(mask: torch.Tensor, point: torch.Tensor, code: int) -> None:
        nonlocal q, region
        q = torch.where(mask[..., None], point, q)
        region = torch.where(mask, torch.full_like(region, code), region)

    def safe_div(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return x / torch.where(y.abs() > tiny, y, torch.full_like(y, tiny))

    e = (d4 - d3) + (d5 - d6)
    put((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + (c - b) * safe_div(d4 - d3, e)[..., None], EBC)
    put((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * safe_div(d2, d2 - d6)[..., None], ECA)
    put((d6 >= 0) & (d5 <= d6), c, VC)
    put((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * safe_div(d1, d1 - d3)[..., None], EAB)
    put((d3 >= 0) & (d4 <= d3), b, VB)
    put((d1 <= 0) & (d2 <= 0), a, VA)
    return q, region


def pseudo_normals(mesh: trimesh.Trimesh) -> np.ndarray:
    """Angle-weighted pseudo-normals per face and region: [F, 7, 3] (face, 3 vertices, 3 edges)."""
    # Baerentzen & Aanaes: the sign of (p - q) . pseudo-normal of the closest
    # feature is the exact inside/outside test for a closed mesh.
    fn = np.asarray(mesh.face_normals, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    angles = np.asarray(mesh.face_angles, dtype=np.float64)
    vn = np.zeros((len(mesh.vertices), 3))
    for k in range(3):
        np.add.at(vn, faces[:, k], fn * angles[:, k : k + 1])
    vn /= np.linalg.norm(vn, axis=1, keepdims=True).clip(1e-12)
    # Edge normal = sum of the normals of the faces sharing it.
    e = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
    key = np.sort(e, axis=1)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    en = np.zeros((inv.max() + 1, 3))
    np.add.at(en, inv, np.repeat(fn, 3, axis=0))
    en /= np.linalg.norm(en, axis=1, keepdims=True).clip(1e-12)
    table = np.empty((len(faces), 7, 3))
    table[:, FACE] = fn
    table[:, VA : VC + 1] = vn[faces]
    table[:, EAB : ECA + 1] = en[inv].reshape(-1, 3, 3)
    return table


def parity_inside(
    tris: np.ndarray, origin: np.ndarray, h: float, shape: tuple[int, int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Inside test of every grid point by counting crossings along +z columns.

    Returns (inside[nx, ny, nz] bool, bad_column[nx, ny] bool) where a bad
    column had an odd number of crossings (a ray grazing an edge).
    """
    nx, ny, nz = shape
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep = np.abs(area2) > 1e-18
    a, b, c, area2 = a[keep], b[keep], c[keep], area2[keep]
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    i0 = np.ceil((lo[:, 0] - origin[0]) / h).astype(np.int64).clip(0, nx)
    i1 = np.floor((hi[:, 0] - origin[0]) / h).astype(np.int64).clip(-1, nx - 1)
    j0 = np.ceil((lo[:, 1] - origin[1]) / h).astype(np.int64).clip(0, ny)
    j1 = np.floor((hi[:, 1] - origin[1]) / h).astype(np.int64).clip(-1, ny - 1)
    ni, nj = (i1 - i0 + 1).clip(0), (j1 - j0 + 1).clip(0)
    cnt = ni * nj
    tri = np.repeat(np.arange(len(a)), cnt)
    start = np.repeat(np.cumsum(cnt) - cnt, cnt)
    local = np.arange(cnt.sum()) - start
    ii = i0[tri] + local // nj[tri]
    jj = j0[tri] + local % nj[tri]
    px = origin[0] + ii * h
    py = origin[1] + jj * h
    A, B, C = a[tri], b[tri], c[tri]
    # Barycentric weights of the column in the projected triangle (strict inside).
    w0 = ((B[:, 0] - px) * (C[:, 1] - py) - (B[:, 1] - py) * (C[:, 0] - px)) / area2[tri]
    w1 = ((C[:, 0] - px) * (A[:, 1] - py) - (C[:, 1] - py) * (A[:, 0] - px)) / area2[tri]
    w2 = 1.0 - w0 - w1
    hit = (w0 > 0) & (w1 > 0) & (w2 > 0)
    z = (w0 * A[:, 2] + w1 * B[:, 2] + w2 * C[:, 2])[hit]
    col = (ii * ny + jj)[hit]
    kz = np.ceil((z - origin[2]) / h).astype(np.int64).clip(0, nz)
    counts = np.zeros((nx * ny, nz + 1), dtype=np.int32)
    np.add.at(counts, (col, kz), 1)
    crossings = np.cumsum(counts, axis=1)
    inside = (crossings[:, :nz] % 2 == 1).reshape(nx, ny, nz)
    bad = (crossings[:, nz] % 2 == 1).reshape(nx, ny)
    return inside, bad


def robust_inside(
    tris: np.ndarray, origin: np.ndarray, h: float, shape: tuple[int, int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Parity along z and along x; returns (inside[nx, ny, nz], doubtful[nx, ny, nz]).

    A ray through a shared edge can miss two crossings at once (e.g. the identical
    fans of a revolved solid's top and bottom), which no parity check detects;
    two ray directions rarely fail at the same point, so disagreement marks doubt.
    """
    inside_z, bad_z = parity_inside(tris, origin, h, shape)
    perm = [1, 2, 0]
    inside_x, bad_x = parity_inside(tris[:, :, perm], origin[perm], h, (shape[1], shape[2], shape[0]))
    inside_x = inside_x.transpose(2, 0, 1)  # (ny, nz, nx) -> (nx, ny, nz)
    bad_x = np.broadcast_to(bad_x[None, :, :], shape)  # bad_x is per (y, z) column
    doubt = (inside_z != inside_x) | bad_z[:, :, None] | bad_x
    return inside_z, doubt


_BRICK = 2  # cells per brick edge in the candidate broad phase
_BLOCK = 8  # cells per block edge (the first level of the broad phase)
_KEY_QUANTUM = 2.0**-26  # m; the distance unit of the candidate sort keys (15 nm; 32 bits reach 64 m)
_CHUNK = 1 << 16  # face-point pairs per block on the CPU (the block's temporaries stay in cache)
_WIDTHS = (2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512)  # list-length classes


def triangle_table(tris: np.ndarray) -> np.ndarray:
    """Per-face constants of the distance kernel, [20, F]: vertex a, an orthonormal frame, edges in it."""
    # A frame per face (e1 along ab, n normal) keeps float32 queries exact to rounding even
    # for long thin faces, where barycentric formulas lose everything to cancellation.
    a = tris[:, 0]
    ab, ac = tris[:, 1] - a, tris[:, 2] - a
    lab = np.linalg.norm(ab, axis=1)
    lac_ = np.linalg.norm(ac, axis=1)
    axis = np.where((lab > 0)[:, None], ab, np.where((lac_ > 0)[:, None], ac, [1.0, 0.0, 0.0]))
    e1 = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    nrm = np.cross(ab, ac)
    area2 = np.linalg.norm(nrm, axis=1)
    longest = np.maximum(np.maximum(lab, lac_), np.linalg.norm(tris[:, 2] - tris[:, 1], axis=1))
    ok = area2 > 1e-9 * longest * longest
    # Degenerate face: any normal orthogonal to e1; only its edges count (ok = 0).
    helper = np.where((np.abs(e1[:, :1]) < 0.9), [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    nrm = np.where(ok[:, None], nrm, np.cross(e1, helper))
    # Rounding leaves the cross product of near-parallel edges off-orthogonal: project it back.
    nrm -= (nrm * e1).sum(1, keepdims=True) * e1
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    e2 = np.cross(nrm, e1)
    L = (ab * e1).sum(1)
    cx, cy = (ac * e1).sum(1), (ac * e2).sum(1)

    def unit(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ln = np.hypot(x, y)
        safe = np.where(ln > 0, ln, 1.0)
        return np.where(ln > 0, x / safe, 0.0), np.where(ln > 0, y / safe, 0.0), ln

    ux, uy, lac = unit(cx, cy)
    wx, wy, lbc = unit(cx - L, cy)
    return np.concatenate([a.T, e1.T, e2.T, nrm.T, np.stack([L, ux, uy, lac, wx, wy, lbc, ok.astype(np.float64)])])


def pair_table(table: np.ndarray) -> np.ndarray:
    """The distance kernel's per-face constants, [20, F], from `triangle_table`'s.

    Rows: frame axes e1, e2, n; minus the frame coordinates of vertex a (so that a point's frame
    coordinates are three fused multiply-adds); the in-plane edge data L, ux, uy, lac, wx, wy, lbc;
    0 for a proper face and -1e30 for a degenerate one (whose inside never counts).
    """
    a, frame = table[0:3], table[3:12].reshape(3, 3, -1)
    offset = -(frame * a[None]).sum(1)
    return np.concatenate([table[3:12], offset, table[12:19], np.where(table[19] > 0, 0.0, -1e30)[None]])


def _pair_dist2(px: torch.Tensor, py: torch.Tensor, pz: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Squared distance of points (px, py, pz) to the faces whose `pair_table` columns are t[20, ...].

    In the face's frame a = (0, 0), b = (L, 0), c = lac (ux, uy); z is the height above the plane.
    Rounding: a few float32 ulps of the coordinates, absolute (long thin faces lose nothing).
    """
    e1x, e1y, e1z, e2x, e2y, e2z, nx, ny, nz, o1, o2, o3, L, ux, uy, lac, wx, wy, lbc, degenerate = t
    x = torch.addcmul(torch.addcmul(torch.addcmul(o1, e1x, px), e1y, py), e1z, pz)
    y = torch.addcmul(torch.addcmul(torch.addcmul(o2, e2x, px), e2y, py), e2z, pz)
    z = torch.addcmul(torch.addcmul(torch.addcmul(o3, nx, px), ny, py), nz, pz)
    zero = x.new_zeros(())
    dx = x - torch.clamp(x, zero, L)
    e_ab = torch.addcmul(dx * dx, y, y)
    s = torch.clamp(torch.addcmul(x * ux, y, uy), zero, lac)
    sx, sy = torch.addcmul(x, s, ux, value=-1), torch.addcmul(y, s, uy, value=-1)
    e_ac = torch.addcmul(sx * sx, sy, sy)
    xb = x - L
    r = torch.clamp(torch.addcmul(xb * wx, y, wy), zero, lbc)
    rx, ry = torch.addcmul(xb, r, wx, value=-1), torch.addcmul(y, r, wy, value=-1)
    e_bc = torch.addcmul(rx * rx, ry, ry)
    edge = torch.minimum(torch.minimum(e_ab, e_ac), e_bc)
    # Inside the triangle (all three edge lines on the inner side) the in-plane distance is 0.
    inner = (
        torch.minimum(torch.minimum(y, torch.addcmul(x * uy, y, ux, value=-1)), torch.addcmul(y * wx, xb, wy, value=-1))
        + degenerate
    )
    return torch.addcmul(torch.where(inner >= 0, zero, edge), z, z)


def closest_on_faces(p: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Closest point q[M, 3] on faces with table columns t[20, M] to p[M, 3], and its region code."""
    ax, ay, az, e1x, e1y, e1z, e2x, e2y, e2z, nx, ny, nz, L, ux, uy, lac, wx, wy, lbc, ok = t
    ap = p - torch.stack([ax, ay, az], 1)
    e1, e2 = torch.stack([e1x, e1y, e1z], 1), torch.stack([e2x, e2y, e2z], 1)
    x, y = (ap * e1).sum(1), (ap * e2).sum(1)
    xb = x - L
    t_ab = torch.minimum(x.clamp(min=0), L)
    s = torch.minimum((x * ux + y * uy).clamp(min=0), lac)
    r = torch.minimum((xb * wx + y * wy).clamp(min=0), lbc)
    cand_x = torch.stack([t_ab, s * ux, L + r * wx], 1)
    cand_y = torch.stack([torch.zeros_like(y), s * uy, r * wy], 1)
    e = (x[:, None] - cand_x) ** 2 + (y[:, None] - cand_y) ** 2
    k = e.argmin(1, keepdim=True)
    qx, qy = cand_x.gather(1, k).squeeze(1), cand_y.gather(1, k).squeeze(1)
    k = k.squeeze(1)
    # Which feature the edge point is: an end (vertex) or the open edge.
    par = torch.stack([t_ab, s, r], 1).gather(1, k[:, None]).squeeze(1)
    length = torch.stack([L, lac, lbc], 1).gather(1, k[:, None]).squeeze(1)
    lo_code = torch.tensor([VA, VA, VB], device=p.device)[k]
    hi_code = torch.tensor([VB, VC, VC], device=p.device)[k]
    mid_code = torch.tensor([EAB, ECA, EBC], device=p.device)[k]
    region = torch.where(par <= 0, lo_code, torch.where(par >= length, hi_code, mid_code))
    inside = (y >= 0) & (y * wx - xb * wy >= 0) & (x * uy - y * ux >= 0) & (ok > 0)
    qx, qy = torch.where(inside, x, qx), torch.where(inside, y, qy)
    region = torch.where(inside, torch.full_like(region, FACE), region)
    q = p - ap + e1 * qx[:, None] + e2 * qy[:, None]
    return q, region


def _face_dist(pts: torch.Tensor, face: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """Exact distance of pts[P, 3] to faces face[P] (one face per point), in table's dtype, as float64."""
    # The face frames keep float32 within ~1e-7 m of exact, plenty for the build and twice as fast.
    pt = pts.to(table.dtype).T
    return _pair_dist2(pt[0], pt[1], pt[2], table.index_select(1, face)).sqrt().double()


class _Evaluate(torch.autograd.Function):
    """Signed distance with a hand-written backward: d's gradient is known in the forward pass."""

    @staticmethod
    def forward(ctx, points: torch.Tensor, sdf: SignedDistanceField) -> tuple[torch.Tensor, torch.Tensor]:
        d, n, g = sdf._evaluate(points.detach())
        ctx.save_for_backward(g)
        ctx.mark_non_differentiable(n)
        return d, n

    @staticmethod
    def backward(ctx, grad_d: torch.Tensor, grad_n: torch.Tensor) -> tuple[torch.Tensor, None]:
        (g,) = ctx.saved_tensors
        return grad_d[:, None] * g, None


def _checked_mesh(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (float64) and faces of a mesh a signed-distance field can be built on (closed, finite)."""
    if len(mesh.faces) == 0:
        raise ObjectError("signed distance needs a mesh with faces; got an empty mesh")
    if not mesh.is_watertight:
        raise ObjectError("signed distance needs a closed (watertight) mesh")
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.isfinite(verts).all():
        raise ObjectError("signed distance needs finite vertex coordinates")
    return verts, np.asarray(mesh.faces, dtype=np.int64)


class SignedDistanceField:
    """Fast signed distance (negative inside) and outward normals of a closed mesh.

    spacing: grid step (m), by default the coarser of `min_spacing` and the step that
    keeps the grid under `max_points`; pad: grid margin around the bbox (m);
    tolerance: largest trilinear miss at a cell centre (m) before the cell is answered
    exactly; surface_cells: cells whose centre lies within this many half-diagonals of
    the surface are answered exactly; sweeps: closest-face propagation passes.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        spacing: float | None = None,
        pad: float = 0.022,
        max_points: int = 300_000,
        min_spacing: float = 0.002,
        sample_spacing: float = 0.002,
        tolerance: float = 1e-4,
        surface_cells: float = 1.0,
        sweeps: int = 6,
    ) -> None:
        verts, faces = _checked_mesh(mesh)
        tris = verts[faces]
        lo, hi = verts.min(0), verts.max(0)
        size = hi - lo + 2 * pad
        if spacing is None:
            spacing = max(min_spacing, float((np.prod(size) / max_points) ** (1 / 3)))
        h = float(spacing)
        # An irrational offset keeps grid columns off symmetry planes and vertices.
        origin = lo - pad - h * 0.3183098861837907
        nx, ny, nz = (int(math.ceil(s / h)) + 2 for s in size)
        shape = (nx, ny, nz)
        self.h, self.origin, self.shape, self.pad = h, origin, shape, pad
        self.band = pad - h

        self._tris64 = torch.from_numpy(tris)
        self._pn64 = torch.from_numpy(pseudo_normals(mesh))
        self._table64 = torch.from_numpy(triangle_table(tris))
        self._pair64 = torch.from_numpy(pair_table(self._table64.numpy()))
        self._table32 = self._pair64.float().contiguous()  # the build's distance kernel (float32)
        samples, self._sample_face = _surface_samples(tris, np.asarray(mesh.area_faces), sample_spacing)
        self._kd = cKDTree(samples)
        # Float32 rounding of the distances that build and read the lists (a few 1e-8 m) is covered by slack.
        self._slack = 1e-6 + 1e-5 * float(np.abs(verts).max())

        d_grid, face = self._signed_grid(tris, sweeps)
        self._build_refinement(d_grid, face, tolerance, surface_cells)
        self._coef64 = torch.from_numpy(_trilinear_coefficients(d_grid))
        self._cache: dict[tuple, dict[str, torch.Tensor]] = {}

    def _signed_grid(self, tris: np.ndarray, sweeps: int) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances at the grid points (shape `self.shape`) and each point's closest face (flat)."""
        origin, h, shape = self.origin, self.h, self.shape
        grid = _grid_points(origin, h, shape)
        dist, face = self._grid_distances(grid, shape, self.pad + 2 * h, sweeps)
        inside, doubt = robust_inside(tris, origin, h, shape)
        sign = np.where(inside.reshape(-1), -1.0, 1.0)
        doubt = doubt.reshape(-1)
        if doubt.any():
            # Rays that graze an edge or disagree: the pseudo-normal test at the closest feature decides.
            sign[doubt] = self._pseudo_normal_sign(grid[doubt], face[doubt])
        return (sign * dist).reshape(shape), face

    def _build_refinement(self, d_grid: np.ndarray, face: np.ndarray, tolerance: float, surface_cells: float) -> None:
        """The cells answered exactly, with their candidate-face lists (where trilinear interpolation misses)."""
        origin, h, shape = self.origin, self.h, self.shape
        half_diag = 0.5 * math.sqrt(3.0) * h
        # Per cell, the exact value at its centre checks trilinear interpolation of its corners.
        cshape = (shape[0] - 1, shape[1] - 1, shape[2] - 1)
        corners = [(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)]
        cv = [d_grid[i : i + cshape[0], j : j + cshape[1], k : k + cshape[2]] for i, j, k in corners]
        corner_mean = np.asarray(sum(cv)) / 8.0
        near = np.abs(corner_mean) < self.band + h
        near_idx = np.nonzero(near.reshape(-1))[0]
        centres = _grid_points(origin + h / 2, h, cshape)[near_idx]
        f3 = face.reshape(shape)
        cface = np.stack(
            [f3[i : i + cshape[0], j : j + cshape[1], k : k + cshape[2]].reshape(-1)[near_idx] for i, j, k in corners],
            axis=1,
        )
        d_c, f_c = self._best_of(centres, cface)
        s_c = self._pseudo_normal_sign(centres, f_c)
        err = np.abs(corner_mean.reshape(-1)[near_idx] - s_c * d_c)
        flag = np.zeros(int(np.prod(cshape)), dtype=bool)
        # The centre is one sample of the cell: a failing cell's neighbours are refined too.
        flag[near_idx] = err > tolerance
        flag = ndimage.binary_dilation(flag.reshape(cshape), iterations=1).reshape(-1)
        flag[near_idx[d_c < surface_cells * half_diag]] = True
        flag &= near.reshape(-1)
        pos = np.full(int(np.prod(cshape)), -1, dtype=np.int64)
        pos[near_idx] = np.arange(len(near_idx))
        cells = np.nonzero(flag)[0]
        sub = pos[cells]
        # Any point p of a cell lies within half_diag of its centre c, so its closest face is
        # within d(p) + half_diag <= d_c + 2 half_diag of c, with d_c the distance to a real face
        # (an upper bound on the exact one). All faces that close make a list that cannot miss.
        reach = d_c[sub] + 2 * half_diag + self._slack
        offs, cand, keys = self._candidates(np.stack(np.unravel_index(cells, cshape), 1), centres[sub], reach)
        # A list's first face is the closest to the centre, at the exact d0 <= d_c: every point of the
        # cell has its closest face within d0 + 2 half-diagonals, so the rest of the list can go.
        offs, cand, keys = _truncate_lists(offs, cand, keys, 2 * half_diag + 2 * self._slack)
        # That first face bounds each query's distance from above (lists hold at least the face of d_c).
        counts = np.diff(offs)
        cface = np.where(counts > 0, cand[np.minimum(offs[:-1], max(len(cand) - 1, 0))] if len(cand) else 0, f_c[sub])
        slot = np.full(int(np.prod(cshape)), -1, dtype=np.int64)
        slot[cells] = np.arange(len(cells))

        self._slot = torch.from_numpy(slot)
        self._offs = torch.from_numpy(offs)
        self._cand = torch.from_numpy(cand.astype(np.int32))
        self._keys = torch.from_numpy(keys)
        self._cface = torch.from_numpy(cface.astype(np.int64))
        self.num_refine_cells = len(cells)
        self.candidates_mean = float(counts.mean()) if len(counts) else 0.0
        self.candidates_max = int(counts.max()) if len(counts) else 0

    # ------------------------------------------------------------------ build helpers
    def _grid_distances(
        self, grid: np.ndarray, shape: tuple[int, int, int], lim: float, sweeps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Unsigned distance and closest face at grid points: nearest-sample face, improved by sweeps."""
        # Tree queries cost most far from the surface: ask them on every other grid point only
        # and let the sweeps below pass the faces on to the rest.
        g3 = grid.reshape(*shape, 3)
        coarse = g3[::2, ::2, ::2].reshape(-1, 3)
        d1, i1 = self._kd.query(coarse, k=1, workers=2, distance_upper_bound=lim + 2 * self.h)
        far = ~np.isfinite(d1)
        if far.any():
            # Beyond the band only the sign matters to accuracy: an approximate nearest sample is plenty.
            d1[far], i1[far] = self._kd.query(coarse[far], k=1, workers=2, eps=0.5)
        cf = self._sample_face[i1].reshape(g3[::2, ::2, ::2].shape[:3])
        face = cf.repeat(2, 0).repeat(2, 1).repeat(2, 2)[: shape[0], : shape[1], : shape[2]].reshape(-1)
        g = torch.from_numpy(grid)
        tab = self._table32
        dist = _face_dist(g, torch.from_numpy(face), tab).numpy()
        # Close to the surface small faces matter and propagation can get stuck between them:
        # there every point also tries the faces of its 4 nearest samples.
        close = np.nonzero(dist < 3 * self.h)[0]
        if len(close):
            _, nn = self._kd.query(grid[close], k=4, workers=2)
            cand = np.concatenate([face[close, None], self._sample_face[nn]], axis=1)
            dist[close], face[close] = self._best_of(grid[close], cand)
        band = (dist < lim + 2 * self.h).reshape(shape)
        face3, dist3 = face.reshape(shape), dist.reshape(shape)
        idx3 = np.arange(len(grid)).reshape(shape)
        # The closest face of a point is almost always the closest face of a grid neighbour
        # (closest-feature propagation); sweep until nothing improves.
        changed = np.ones(shape, dtype=bool)
        for _ in range(sweeps):
            now = np.zeros(shape, dtype=bool)
            for axis in range(3):
                for step in (1, -1):
                    n = shape[axis]
                    dst = [slice(None)] * 3
                    srcs = [slice(None)] * 3
                    dst[axis] = slice(1, n) if step == 1 else slice(0, n - 1)
                    srcs[axis] = slice(0, n - 1) if step == 1 else slice(1, n)
                    dst_t, src_t = tuple(dst), tuple(srcs)
                    fn = face3[src_t]
                    m = band[dst_t] & changed[src_t] & (fn != face3[dst_t])
                    if not m.any():
                        continue
                    ids = idx3[dst_t][m]
                    cf = fn[m]
                    dn = _face_dist(g[ids], torch.from_numpy(cf), tab).numpy()
                    better = dn < dist3.reshape(-1)[ids] - 1e-12
                    ids, cf, dn = ids[better], cf[better], dn[better]
                    face3.reshape(-1)[ids] = cf
                    dist3.reshape(-1)[ids] = dn
                    now.reshape(-1)[ids] = True
            changed = now
            if not changed.any():
                break
        return dist3.reshape(-1), face3.reshape(-1)

    def _best_of(self, pts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the closest of faces[P, k] per point, and that face."""
        p = torch.from_numpy(pts)
        k = faces.shape[1]
        rep = p.repeat_interleave(k, dim=0)
        d2 = _face_dist(rep, torch.from_numpy(faces.reshape(-1)), self._table32).reshape(-1, k)
        best = d2.argmin(1).numpy()
        return d2.numpy()[np.arange(len(pts)), best], faces[np.arange(len(pts)), best]

    def _pseudo_normal_sign(self, pts: np.ndarray, face: np.ndarray) -> np.ndarray:
        """Sign (-1 inside) at points whose closest face is given, by the pseudo-normal of the closest feature."""
        p = torch.from_numpy(pts)
        q, reg = closest_on_faces(p, self._table64[:, torch.from_numpy(face)])
        n = self._pn64[torch.from_numpy(face), reg]
        return np.where(((p - q) * n).sum(1).numpy() < 0, -1.0, 1.0)

    def _candidates(
        self, cell3: np.ndarray, centres: np.ndarray, reach: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All faces within reach[M] of centres[M, 3]: blocks of 8^3 cells, then bricks of 2^3, then cells.

        Returns CSR offsets[M + 1], faces and sort keys (cell << 32 | distance from the centre in
        key quanta, rounded down); every cell's faces are in increasing distance.
        """
        h = self.h
        # A face within reach of a cell centre c is within reach + |c - b| of the centre b of any box
        # holding c; each level keeps the faces within its own such bound (exact distances), and the
        # next level only looks at its parent's list.
        brick = cell3 // _BRICK
        ub, b_of = np.unique(brick, axis=0, return_inverse=True)
        b_of = b_of.reshape(-1)
        b_cen = self.origin + (ub * _BRICK + _BRICK / 2) * h
        b_need = np.zeros(len(ub))
        np.maximum.at(b_need, b_of, reach + np.linalg.norm(centres - b_cen[b_of], axis=1))
        block = ub // (_BLOCK // _BRICK)
        uk, k_of = np.unique(block, axis=0, return_inverse=True)
        k_of = k_of.reshape(-1)
        k_cen = self.origin + (uk * _BLOCK + _BLOCK / 2) * h
        k_need = np.zeros(len(uk))
        np.maximum.at(k_need, k_of, b_need + np.linalg.norm(b_cen - k_cen[k_of], axis=1))
        n_faces = len(self._tris64)
        root = (np.array([0, n_faces]), np.arange(n_faces))
        k_off, k_faces, _ = self._within(root, np.zeros(len(uk), np.int64), k_cen, k_need)
        b_off, b_faces, _ = self._within((k_off, k_faces), k_of, b_cen, b_need)
        return self._within((b_off, b_faces), b_of, centres, reach, sort=True)

    def _within(
        self,
        parent: tuple[np.ndarray, np.ndarray],
        of: np.ndarray,
        pts: np.ndarray,
        lim: np.ndarray,
        sort: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Faces of the parent list (CSR offsets, faces) of each point's parent `of` within lim of the point.

        Returns CSR offsets, faces and, with sort, the lists in increasing distance and their sort keys.
        """
        p_off, p_faces = parent
        width = (p_off[1:] - p_off[:-1])[of]
        order = np.argsort(width, kind="stable")
        pts_t = torch.from_numpy(pts).float()
        lim2 = torch.from_numpy((lim + self._slack) ** 2).float()
        faces_t = torch.from_numpy(np.concatenate([p_faces, np.zeros(int(width.max(initial=0)), np.int64)]))
        start_t = torch.from_numpy(p_off[:-1][of])
        width_t = torch.from_numpy(width)
        w_sorted = np.maximum(width[order], 1)
        owners, faces, dists = [], [], []
        i = 0
        while i < len(order):
            # The most points (ascending widths) whose block [points, widest] stays within _CHUNK.
            k = np.arange(1, min(len(order) - i, _CHUNK) + 1)
            take = max(1, int((k * w_sorted[i : i + len(k)] <= _CHUNK).sum()))
            w = int(w_sorted[i + take - 1])
            idx = torch.from_numpy(order[i : i + take])
            i += take
            col = torch.arange(w)
            f = faces_t[start_t[idx, None] + col]
            q = pts_t[idx].T[:, :, None]
            d2 = _pair_dist2(q[0], q[1], q[2], self._table32.index_select(1, f.reshape(-1)).view(-1, len(idx), w))
            r, c = torch.nonzero((d2 <= lim2[idx, None]) & (col < width_t[idx, None]), as_tuple=True)
            owners.append(idx[r].numpy())
            faces.append(f[r, c].numpy())
            if sort:
                dists.append(d2[r, c].double().sqrt().numpy())
        owner_a = np.concatenate(owners) if owners else np.zeros(0, np.int64)
        face_a = np.concatenate(faces) if faces else np.zeros(0, np.int64)
        counts = np.bincount(owner_a, minlength=len(pts))
        offs = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        if not sort:
            srt = np.argsort(owner_a, kind="stable")
            return offs, face_a[srt], np.zeros(0, np.int64)
        dist_a = np.concatenate(dists) if dists else np.zeros(0)
        # Each list sorted by distance from its point (rounded down to the key quantum): a query
        # then only reads the prefix that can hold its closest face.
        key = (owner_a.astype(np.int64) << 32) | np.floor(dist_a / _KEY_QUANTUM).astype(np.int64)
        srt = np.argsort(key, kind="stable")
        return offs, face_a[srt].astype(np.int64), key[srt]

    # ------------------------------------------------------------------ queries
    def _tensors(self, device: torch.device, dtype: torch.dtype) -> dict[str, torch.Tensor]:
        key = (device, dtype)
        if key not in self._cache:
            self._cache[key] = {
                "coef": self._coef64.T.to(device=device, dtype=dtype).contiguous(),  # [8, cells]
                "tris": self._tris64.to(device=device, dtype=dtype),
                "pn": self._pn64.to(device=device, dtype=dtype),
                "table": self._table64.to(device=device, dtype=dtype).contiguous(),
                "slot": self._slot.to(device),
                "offs": self._offs.to(device),
                # Padded so that a block may read up to its width past any list's start.
                "cand": torch.cat([self._cand, self._cand.new_zeros(max(_WIDTHS) + self.candidates_max)]).to(device),
                "keys": self._keys.to(device),
                "cface": self._cface.to(device),
                "pair": self._pair64.to(device=device, dtype=dtype).contiguous(),
                "origin": torch.as_tensor(self.origin, device=device, dtype=dtype),
                "upper": torch.as_tensor([s - 1 for s in self.shape], device=device, dtype=dtype),
                "cmax": torch.as_tensor([s - 2 for s in self.shape], device=device, dtype=torch.int64),
            }
        return self._cache[key]

    def __call__(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Signed distance d[...] (negative inside) and unit outward normals[..., 3] of points[..., 3]."""
        if not torch.is_tensor(points):
            points = torch.as_tensor(points, dtype=torch.float32)
        if points.shape[-1] != 3:
            raise ObjectError(f"points must have shape [..., 3], got {tuple(points.shape)}")
        if not points.is_floating_point():
            points = points.float()
        lead = points.shape[:-1]
        d, n = _Evaluate.apply(points.reshape(-1, 3), self)
        return d.reshape(lead), n.reshape(*lead, 3)

    def _evaluate(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Distance, normal and gradient of d at points p[N, 3] (no autograd)."""
        T = self._tensors(p.device, p.dtype)
        u = (p - T["origin"]) / self.h
        uc = torch.minimum(torch.maximum(u, torch.zeros_like(u)), T["upper"])
        cell = torch.minimum(uc.floor().long(), T["cmax"])
        f = uc - cell
        cs = self.shape
        flat = (cell[:, 0] * (cs[1] - 1) + cell[:, 1]) * (cs[2] - 1) + cell[:, 2]
        c0, c1, c2, c3, c4, c5, c6, c7 = T["coef"].index_select(1, flat)
        x, y, z = f.T
        d = c0 + x * (c1 + y * c4 + z * (c5 + y * c7)) + y * (c2 + z * c6) + z * c3
        g = (
            torch.stack(
                [c1 + y * c4 + z * (c5 + y * c7), c2 + x * c4 + z * (c6 + x * c7), c3 + x * c5 + y * (c6 + x * c7)],
                dim=1,
            )
            / self.h
        )
        # Outside the grid: grid value at the clamped point plus the distance to the grid.
        off = u - uc
        out_vec = off * self.h
        out_dist = out_vec.norm(dim=-1)
        outside = out_dist > 0
        n = g / g.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        if bool(outside.any()):
            unit = out_vec / out_dist.clamp_min(1e-30)[:, None]
            d = d + out_dist
            g = torch.where(off != 0, torch.zeros_like(g), g) + unit
            n = torch.where(outside[:, None], unit, n)
        slot = T["slot"][flat]
        sel = torch.nonzero((slot >= 0) & ~outside).squeeze(1)
        if len(sel):
            d_ref, n_ref = self._refine(p[sel], slot[sel], cell[sel], T)
            d = d.index_put((sel,), d_ref)
            n = n.index_put((sel,), n_ref)
            g = g.index_put((sel,), n_ref)
        return d, n, g

    def _refine(
        self, ps: torch.Tensor, slot: torch.Tensor, cell: torch.Tensor, T: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Exact signed distance and normal from each cell's candidate faces (a list that cannot miss)."""
        offs, keys, table = T["offs"], T["keys"], T["table"]
        start = offs[slot]
        # Upper bound u: the distance to the centre's closest face. The closest face f of p has
        # |c - f| <= |p - f| + |p - c| <= u + |p - c|, so only that prefix of the sorted list is read.
        fc = T["cface"][slot]
        pt = ps.T
        u2 = _pair_dist2(pt[0], pt[1], pt[2], T["pair"].index_select(1, fc))
        centre = T["origin"] + (cell.to(ps.dtype) + 0.5) * self.h
        thr = u2.sqrt() + (ps - centre).norm(dim=1) + self._slack
        tq = (thr / _KEY_QUANTUM).floor().clamp(max=2.0**32 - 1).long()
        cnt = torch.searchsorted(keys, (slot << 32) | tq, right=True) - start
        bface = self._closest_listed(ps, start, cnt, fc, T)
        q, reg = closest_on_faces(ps, table.index_select(1, bface))
        pn = T["pn"][bface, reg]
        diff = ps - q
        dist = diff.norm(dim=-1)
        sign = torch.where((diff * pn).sum(-1) < 0, -1.0, 1.0).to(ps.dtype)
        unit = diff / dist.clamp_min(1e-30)[:, None]
        # On the surface itself (p - q) has no direction; the pseudo-normal stands in.
        nrm = torch.where((dist > 1e-7)[:, None], sign[:, None] * unit, pn)
        # Envelope theorem: d's gradient is the unit vector to the closest point.
        return sign * dist, nrm

    def _closest_listed(
        self, ps: torch.Tensor, start: torch.Tensor, cnt: torch.Tensor, fc: torch.Tensor, T: dict[str, torch.Tensor]
    ) -> torch.Tensor:
        """Closest of the faces cand[start : start + cnt] to each point ps[M] (fc where the list is fc alone)."""
        # Points go in blocks of similar prefix length, as dense [points, width] matrices; a row's
        # entries past its prefix become fc, the list's first face, so that a point's answer does not
        # depend on the batch it came in (ties go to the first listed face).
        cand, pair = T["cand"], T["pair"]
        bface = fc.clone()
        fc32 = fc.to(cand.dtype)
        order = torch.argsort(cnt, stable=True)
        cs = cnt[order]
        bounds = torch.searchsorted(cs, torch.tensor((1,) + _WIDTHS, device=cs.device), right=True).tolist()
        bounds.append(len(cs))
        chunk = _CHUNK if ps.device.type == "cpu" else _CHUNK * 16
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            if hi <= lo:
                continue
            w = int(cs[hi - 1])
            step = max(1, chunk // w)
            col = torch.arange(w, device=ps.device)
            for a in range(lo, hi, step):
                idx = order[a : min(hi, a + step)]
                f = torch.where(col < cnt[idx, None], cand[start[idx, None] + col], fc32[idx, None])
                t = pair.index_select(1, f.reshape(-1)).view(-1, len(idx), w)
                q = ps[idx].T[:, :, None]
                k = _pair_dist2(q[0], q[1], q[2], t).argmin(1, keepdim=True)
                bface[idx] = f.gather(1, k).squeeze(1).long()
        return bface


def _truncate_lists(
    offs: np.ndarray, cand: np.ndarray, keys: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drop the entries of sorted CSR lists that lie more than margin beyond their list's first entry."""
    if len(cand) == 0:
        return offs, cand, keys
    counts = np.diff(offs)
    owner = np.repeat(np.arange(len(counts)), counts)
    first = keys[np.minimum(offs[:-1], len(keys) - 1)]
    keep = (keys - first[owner]) * _KEY_QUANTUM <= margin
    counts = np.bincount(owner[keep], minlength=len(counts))
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), cand[keep], keys[keep]


def _trilinear_coefficients(d: np.ndarray) -> np.ndarray:
    """Per cell the 8 coefficients of d = c0 + c1 x + c2 y + c3 z + c4 xy + c5 xz + c6 yz + c7 xyz."""
    nx, ny, nz = (s - 1 for s in d.shape)

    def v(i: int, j: int, k: int) -> np.ndarray:
        return d[i : i + nx, j : j + ny, k : k + nz]

    v000, v100, v010, v001 = v(0, 0, 0), v(1, 0, 0), v(0, 1, 0), v(0, 0, 1)
    v110, v101, v011, v111 = v(1, 1, 0), v(1, 0, 1), v(0, 1, 1), v(1, 1, 1)
    coef = np.stack(
        [
            v000,
            v100 - v000,
            v010 - v000,
            v001 - v000,
            v110 - v100 - v010 + v000,
            v101 - v100 - v001 + v000,
            v011 - v010 - v001 + v000,
            v111 - v110 - v101 - v011 + v100 + v010 + v001 - v000,
        ],
        axis=-1,
    )
    return np.ascontiguousarray(coef.reshape(-1, 8))


def _grid_points(origin: np.ndarray, h: float, shape: tuple[int, int, int]) -> np.ndarray:
    axes = [origin[i] + h * np.arange(shape[i]) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _surface_samples(tris: np.ndarray, area: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic surface samples: every face's centroid plus a lattice proportional to area."""
    n_extra = np.floor(area / (spacing * spacing)).astype(np.int64).clip(0, 200)
    face = np.concatenate([np.arange(len(tris)), np.repeat(np.arange(len(tris)), n_extra)])
    rng = np.random.default_rng(0)
    u, v = rng.random(len(face)), rng.random(len(face))
    u[: len(tris)] = v[: len(tris)] = 1.0 / 3.0
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tris[face]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    # Vertices too, so that corners always have a sample of an adjacent face.
    pts = np.concatenate([pts, tris[:, 0], tris[:, 1], tris[:, 2]])
    face = np.concatenate([face, np.arange(len(tris)), np.arange(len(tris)), np.arange(len(tris))])
    return pts, face


def accuracy_queries(obj, n: int, seed: int = 0) -> np.ndarray:
    """Query points of the acceptance mix: half within 1 cm of the surface, half uniform in the bbox + 3 cm."""
    rng = np.random.default_rng(seed)
    p, nn, _ = obj.sample_points(n // 2, seed)
    near = p + nn * rng.uniform(-0.01, 0.01, (n // 2, 1)).astype(np.float32)
    lo, hi = obj.mesh.bounds
    far = rng.uniform(lo - 0.03, hi + 0.03, (n - n // 2, 3)).astype(np.float32)
    return np.concatenate([near, far])
