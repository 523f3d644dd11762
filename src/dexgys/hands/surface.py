"""Per-link surface meshes from a compiled MuJoCo model, and area-proportional point sampling on them."""

from __future__ import annotations

from typing import cast

import mujoco
import numpy as np
import trimesh

from dexgys.hands.collision import BOX, CAPSULE, CYLINDER, SPHERE


def geom_mesh(model: mujoco.MjModel, gid: int) -> trimesh.Trimesh:
    """The surface of geom `gid` as a triangle mesh in its body's frame."""
    gtype = int(model.geom_type[gid])
    size = model.geom_size[gid]
    if gtype == int(mujoco.mjtGeom.mjGEOM_MESH):
        mid = model.geom_dataid[gid]
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        mesh = trimesh.Trimesh(
            model.mesh_vert[v0 : v0 + nv].copy(), model.mesh_face[f0 : f0 + nf].copy(), process=False
        )
    elif gtype == SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    elif gtype == CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[24, 24])
    elif gtype == BOX:
        mesh = trimesh.creation.box(extents=2 * size[:3])
    elif gtype == CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
    else:
        raise ValueError(f"geom {model.geom(gid).name!r}: unsupported type {gtype} for surface sampling")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[gid])
    tf = np.eye(4)
    tf[:3, :3] = rot.reshape(3, 3)
    tf[:3, 3] = model.geom_pos[gid]
    mesh.apply_transform(tf)
    return mesh


def link_meshes(model: mujoco.MjModel, visual: bool = True) -> dict[int, trimesh.Trimesh]:
    """Link index (body id - 1) -> its surface: visual geoms where the link has them, else collision geoms."""
    is_vis = (model.geom_contype == 0) & (model.geom_conaffinity == 0)
    out: dict[int, trimesh.Trimesh] = {}
    for b in range(1, model.nbody):
        # Tiny placeholder geoms (e.g. 1 mm boxes some MJCFs put on massless bodies) carry no surface.
        gids = [int(g) for g in np.nonzero(model.geom_bodyid == b)[0] if model.geom_rbound[g] > 2e-3]
        vis = [g for g in gids if is_vis[g]]
        col = [g for g in gids if not is_vis[g]]
        chosen = vis if (visual and vis) else col
        if chosen:
            # trimesh types concatenate as returning any Geometry; meshes in give a mesh out.
            out[b - 1] = cast(trimesh.Trimesh, trimesh.util.concatenate([geom_mesh(model, g) for g in chosen]))
    return out


def allocate(areas: np.ndarray, n: int) -> np.ndarray:
    """Split n points over parts in proportion to area (largest remainder, ties by index)."""
    share = areas / areas.sum() * n
    counts = np.floor(share).astype(np.int64)
    rest = n - counts.sum()
    order = np.argsort(-(share - counts), kind="stable")
    counts[order[:rest]] += 1
    return counts


def sample_link_surfaces(
    meshes: dict[int, trimesh.Trimesh], n: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n points over all links, area-proportional: (link ids [n], local points [n, 3], local normals [n, 3])."""
    rng = np.random.default_rng(seed)
    links = sorted(meshes)
    areas = np.array([meshes[k].area for k in links])
    counts = allocate(areas, n)
    ids, pts, nrm = [], [], []
    for link, c in zip(links, counts):
        if c == 0:
            continue
        m = meshes[link]
        fa = m.area_faces
        face = rng.choice(len(fa), size=c, p=fa / fa.sum())
        u, v = rng.random(c), rng.random(c)
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        tri = m.triangles[face]
        p = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
        ids.append(np.full(c, link))
        pts.append(p)
        nrm.append(m.face_normals[face])
    return np.concatenate(ids), np.concatenate(pts), np.concatenate(nrm)
