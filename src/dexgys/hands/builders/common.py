"""Steps every hand builder shares: collision/visual tagging, primitive collision shapes, self-collision excludes."""

from __future__ import annotations

import mujoco
import numpy as np

from dexgys.errors import DexgysError
from dexgys.hands.config import HandConfig


class HandBuildError(DexgysError, RuntimeError):
    """A hand description could not be turned into a usable model."""


def is_visual(geom: mujoco.MjsGeom) -> bool:
    """Visual-only geoms are those that collide with nothing."""
    return geom.contype == 0 and geom.conaffinity == 0


def _iter_bodies(body: mujoco.MjsBody):
    yield body
    for child in body.bodies:
        yield from _iter_bodies(child)


def _capsule_from_points(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Fit a capsule to vertices: axis = principal direction, radius = mean extent across it."""
    centre = 0.5 * (pts.max(0) + pts.min(0))
    c = pts - centre
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    axis = vt[0]
    along = c @ axis
    across = c - along[:, None] * axis
    radius = float(np.mean(np.sort(np.linalg.norm(across, axis=1))[-max(1, len(pts) // 10) :]))
    half = max(0.0, 0.5 * (along.max() - along.min()) - radius)
    mid = centre + axis * 0.5 * (along.max() + along.min())
    return mid, axis, radius, half


def _quat_z_to(axis: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) rotating +z onto `axis`."""
    q = np.zeros(4)
    mujoco.mju_quatZ2Vec(q, axis.astype(np.float64))
    return q


def replace_mesh_collisions(spec: mujoco.MjSpec) -> int:
    """Replace every colliding mesh geom by a fitted capsule (in the same body); returns how many."""
    model = spec.compile()
    replaced = 0
    for body in _iter_bodies(spec.worldbody):
        for geom in body.geoms:
            if is_visual(geom) or geom.type != mujoco.mjtGeom.mjGEOM_MESH:
                continue
            mg = model.geom(geom.name) if geom.name else None
            gid = mg.id if mg is not None else _find_geom_id(model, body.name, geom)
            mid = model.geom_dataid[gid]
            start, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            verts = model.mesh_vert[start : start + n].astype(np.float64)
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[gid])
            pts = verts @ rot.reshape(3, 3).T + model.geom_pos[gid]  # into the body frame
            centre, axis, radius, half = _capsule_from_points(pts)
            geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE if half > 1e-4 else mujoco.mjtGeom.mjGEOM_SPHERE
            geom.meshname = ""
            geom.size = np.array([radius, half, 0.0])
            geom.pos = centre
            geom.quat = _quat_z_to(axis)
            replaced += 1
    return replaced


def _find_geom_id(model: mujoco.MjModel, body_name: str, geom: mujoco.MjsGeom) -> int:
    bid = model.body(body_name).id
    cands = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == bid
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
        and not (model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0)
    ]
    if not cands:
        raise HandBuildError(f"could not locate collision mesh geom of body {body_name!r}")
    return cands[0]


def tag_collisions(spec: mujoco.MjSpec) -> None:
    """Make every non-visual geom collide with hands and objects alike (self-collision on)."""
    for body in _iter_bodies(spec.worldbody):
        for geom in body.geoms:
            if not is_visual(geom):
                geom.contype = 1
                geom.conaffinity = 1
                geom.group = 3


def has_collision(body: mujoco.MjsBody) -> bool:
    """True if the body owns at least one colliding geom."""
    return any(not is_visual(g) for g in body.geoms)


def add_adjacent_excludes(spec: mujoco.MjSpec) -> list[tuple[str, str]]:
    """Exclude contacts between each colliding body and its nearest colliding ancestor (joint neighbours)."""
    pairs: list[tuple[str, str]] = []

    def walk(body: mujoco.MjsBody, ancestor: str | None) -> None:
        here = ancestor
        if has_collision(body) and body.name != "world":
            if ancestor is not None:
                pairs.append((ancestor, body.name))
            here = body.name
        for child in body.bodies:
            walk(child, here)

    for top in spec.worldbody.bodies:
        walk(top, None)
    for a, b in pairs:
        ex = spec.add_exclude()
        ex.bodyname1 = a
        ex.bodyname2 = b
    return pairs


def strip_actuation(spec: mujoco.MjSpec) -> None:
    """Drop actuators, tendons, sensors and equality constraints: kinematics and simulation add their own."""
    for kind in ("actuators", "tendons", "sensors", "equalities"):
        for item in list(getattr(spec, kind)):
            spec.delete(item)


def finalize(spec: mujoco.MjSpec, cfg: HandConfig) -> mujoco.MjSpec:
    """Shared last steps: primitive collisions, self-collision flags and excludes, root check."""
    replace_mesh_collisions(spec)
    tag_collisions(spec)
    add_adjacent_excludes(spec)
    roots = list(spec.worldbody.bodies)
    if len(roots) != 1 or roots[0].name != cfg.root:
        raise HandBuildError(
            f"hand {cfg.name!r}: expected a single root body {cfg.root!r} under the world, got {[b.name for b in roots]}"
        )
    spec.modelname = cfg.name
    return spec
