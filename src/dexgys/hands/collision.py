"""Signed distance to a hand's collision primitives (sphere, capsule, box, cylinder), batched and differentiable.

Sign convention of the whole project: negative inside a solid, positive outside.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from torch import Tensor

from dexgys.geometry.rotations import quaternion_to_matrix

SPHERE, CAPSULE, BOX, CYLINDER = (
    int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_BOX),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER),
)
SUPPORTED = {SPHERE: "sphere", CAPSULE: "capsule", BOX: "box", CYLINDER: "cylinder"}


def collision_geom_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the geoms that collide (visual-only geoms have contype = conaffinity = 0)."""
    return np.nonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))[0]


def self_collision_pairs(model: mujoco.MjModel, root_free: bool = True) -> np.ndarray:
    """Which pairs of the collision geoms (`collision_geom_ids` order) MuJoCo collides with each other [G, G].

    MuJoCo's rules: contype/conaffinity, no contact within one weld group (bodies joined without a joint),
    none between a body and its parent (filterparent, unless the parent is the world) and none for an <exclude>d
    pair. `root_free`: the root body moves on a free joint, as in the simulator's scene (`dexgys.sim.scene`).
    """
    ids = collision_geom_ids(model)
    nb = model.nbody

    def weld(b: int) -> int:
        while b > 0 and model.body_jntnum[b] == 0 and not (root_free and b == 1):
            b = int(model.body_parentid[b])
        return b

    welds = np.array([weld(b) for b in range(nb)])
    parent_weld = welds[model.body_parentid[welds]]  # the weld group of each weld group's parent
    excluded = {int(sig) for sig in model.exclude_signature[: model.nexclude]}
    filter_parent = not (model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    body = model.geom_bodyid[ids]
    out = np.zeros((len(ids), len(ids)), dtype=bool)
    for i, gi in enumerate(ids):
        for j in range(i + 1, len(ids)):
            gj = ids[j]
            if not (
                (model.geom_contype[gi] & model.geom_conaffinity[gj])
                or (model.geom_contype[gj] & model.geom_conaffinity[gi])
            ):
                continue
            wi, wj = welds[body[i]], welds[body[j]]
            if wi == wj:
                continue
            # MuJoCo's filterparent: a group and its parent group do not collide unless one is the world.
            if filter_parent and wi > 0 and wj > 0 and (parent_weld[body[i]] == wj or parent_weld[body[j]] == wi):
                continue
            bi, bj = int(body[i]), int(body[j])
            if ((bi << 16) + bj) in excluded or ((bj << 16) + bi) in excluded:
                continue
            out[i, j] = out[j, i] = True
    return out


def _safe_norm(x: Tensor, dim: int = -1) -> Tensor:
    # sqrt has an infinite gradient at 0; the epsilon keeps gradients finite on the medial axis.
    return torch.sqrt((x * x).sum(dim) + 1e-18)


def sdf_sphere(p: Tensor, size: Tensor) -> Tensor:
    """Sphere of radius size[..., 0] at the origin."""
    return _safe_norm(p) - size[..., 0]


def sdf_capsule(p: Tensor, size: Tensor) -> Tensor:
    """MuJoCo capsule: radius size[..., 0], half-length size[..., 1] along z."""
    h = size[..., 1]
    z = torch.maximum(torch.minimum(p[..., 2], h), -h)
    d = p - torch.stack([torch.zeros_like(z), torch.zeros_like(z), z], dim=-1)
    return _safe_norm(d) - size[..., 0]


def sdf_box(p: Tensor, size: Tensor) -> Tensor:
    """Box with half-extents size[..., :3]."""
    q = p.abs() - size[..., :3]
    outside = _safe_norm(q.clamp_min(0.0)) - 1e-9
    inside = q.max(dim=-1).values.clamp_max(0.0)
    return torch.where(q.max(dim=-1).values > 0, outside, inside)


def sdf_cylinder(p: Tensor, size: Tensor) -> Tensor:
    """MuJoCo cylinder: radius size[..., 0], half-height size[..., 1] along z."""
    q = torch.stack([_safe_norm(p[..., :2]) - size[..., 0], p[..., 2].abs() - size[..., 1]], dim=-1)
    outside = _safe_norm(q.clamp_min(0.0)) - 1e-9
    inside = q.max(dim=-1).values.clamp_max(0.0)
    return torch.where(q.max(dim=-1).values > 0, outside, inside)


_SDF = {SPHERE: sdf_sphere, CAPSULE: sdf_capsule, BOX: sdf_box, CYLINDER: sdf_cylinder}


class CollisionShapes(torch.nn.Module):
    """The collision primitives of a hand, grouped by type, in their link frames."""

    def __init__(self, model: mujoco.MjModel) -> None:
        super().__init__()
        ids = collision_geom_ids(model)
        bad = [model.geom(i).name or f"#{i}" for i in ids if int(model.geom_type[i]) not in SUPPORTED]
        if bad:
            raise ValueError(f"collision geoms of unsupported type (use sphere/capsule/box/cylinder): {bad}")
        self.types: list[int] = sorted({int(model.geom_type[i]) for i in ids})
        self.geom_ids = ids
        for t in self.types:
            sel = ids[model.geom_type[ids] == t]
            self.register_buffer(f"link_{t}", torch.tensor(model.geom_bodyid[sel] - 1, dtype=torch.long))
            self.register_buffer(f"pos_{t}", torch.tensor(model.geom_pos[sel], dtype=torch.float64))
            self.register_buffer(
                f"rot_{t}", quaternion_to_matrix(torch.tensor(model.geom_quat[sel], dtype=torch.float64))
            )
            self.register_buffer(f"size_{t}", torch.tensor(model.geom_size[sel], dtype=torch.float64))
        self.register_buffer("geom_link", torch.tensor(model.geom_bodyid[ids] - 1, dtype=torch.long))

    def geom_distances(self, points: Tensor, link_pos: Tensor, link_rot: Tensor) -> Tensor:
        """Signed distance of points [B, P, 3] to every collision geom: [B, G, P] (grouped by type)."""
        out = []
        dtype = points.dtype
        for t in self.types:
            link = getattr(self, f"link_{t}")
            gr = link_rot[:, link] @ getattr(self, f"rot_{t}").to(dtype)  # [B, G, 3, 3]
            gp = link_pos[:, link] + (link_rot[:, link] @ getattr(self, f"pos_{t}").to(dtype)[..., None]).squeeze(-1)
            # Points into each geom's frame: R^T (x - t), as a batched matmul [B, G, P, 3].
            local = (points[:, None] - gp[:, :, None]) @ gr
            size = getattr(self, f"size_{t}").to(dtype)[None, :, None, :]
            out.append(_SDF[t](local, size))
        return torch.cat(out, dim=1)

    def signed_distance(self, points: Tensor, link_pos: Tensor, link_rot: Tensor) -> Tensor:
        """Signed distance [B, P] to the union of the collision geoms."""
        return self.geom_distances(points, link_pos, link_rot).min(dim=1).values
