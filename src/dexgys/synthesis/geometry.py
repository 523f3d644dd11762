"""Fast batched geometry for the synthesis and retargeting loops: hand SDF, coarse object SDF, object clouds."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import torch
from torch import Tensor

from dexgys.geometry.rotations import quaternion_to_matrix
from dexgys.hands import HandModel
from dexgys.hands.collision import collision_geom_ids
from dexgys.hands.points import LinkPoints

if TYPE_CHECKING:
    from dexgys.objects import ObjectAsset  # annotations only: this module does not load dexgys.objects

_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)


class RoundedBoxSDF(torch.nn.Module):
    """Signed distance to a hand's collision geoms, each written as a rounded box.

    Sphere = (0 extents, radius), capsule = (half-length along z, radius), box = (half extents, radius 0):
    one formula covers all three exactly, so the distance equals `HandModel.signed_distance` while running on
    [B, P, G] tensors (dense) or on a few candidate geoms per point (`candidates`), which the retargeting
    refinement uses because its hand moves only millimetres.
    """

    # Buffers (register_buffer), declared so that they read as tensors rather than `Tensor | Module`.
    link: Tensor  # [G] link index of each geom
    pos: Tensor  # [G, 3] geom centre in its link's frame
    rot: Tensor  # [G, 3, 3] geom rotation in its link's frame
    half_ext: Tensor  # [G, 3] half extents of the inner box
    radius_: Tensor  # [G] rounding radius

    def __init__(self, hand: HandModel) -> None:
        super().__init__()
        m = hand.mj_model
        ids = collision_geom_ids(m)
        link, pos, quat, half, rad = [], [], [], [], []
        for g in ids:
            t = int(m.geom_type[g])
            s = m.geom_size[g]
            if t == _SPHERE:
                half.append([0.0, 0.0, 0.0])
                rad.append(s[0])
            elif t == _CAPSULE:
                half.append([0.0, 0.0, s[1]])
                rad.append(s[0])
            elif t == _BOX:
                half.append(list(s[:3]))
                rad.append(0.0)
            else:
                raise ValueError(
                    f"hand {hand.name!r}: geom {m.geom(g).name or g} has type "
                    f"{mujoco.mjtGeom(t).name}, which the fast SDF does not cover"
                )
            link.append(int(m.geom_bodyid[g]) - 1)
            pos.append(m.geom_pos[g])
            quat.append(m.geom_quat[g])
        dt = hand.dtype
        dev = hand.device
        self.register_buffer("link", torch.tensor(link, dtype=torch.long, device=dev))
        self.register_buffer("pos", torch.tensor(np.array(pos), dtype=dt, device=dev))
        self.register_buffer("rot", quaternion_to_matrix(torch.tensor(np.array(quat), dtype=torch.float64)).to(dev, dt))
        self.register_buffer("half_ext", torch.tensor(half, dtype=dt, device=dev))
        self.register_buffer("radius_", torch.tensor(rad, dtype=dt, device=dev))

    @property
    def n_geoms(self) -> int:
        """Number of collision geoms G."""
        return int(self.link.shape[0])

    def frames(self, link_pos: Tensor, link_rot: Tensor) -> tuple[Tensor, Tensor]:
        """World centres [B, G, 3] and rotations [B, G, 3, 3] of the geoms."""
        r = link_rot[:, self.link]
        c = link_pos[:, self.link] + (r @ self.pos.to(r)[..., None]).squeeze(-1)
        return c, r @ self.rot.to(r)

    def geom_distances(self, points: Tensor, link_pos: Tensor, link_rot: Tensor) -> Tensor:
        """Signed distance of points [B, P, 3] to every geom: [B, P, G]."""
        c, r = self.frames(link_pos, link_rot)
        b, g = c.shape[:2]
        # local = R^T (x - c) for all geoms in one matmul: [B, P, 3] @ [B, 3, 3G].
        local = (points @ r.permute(0, 2, 1, 3).reshape(b, 3, g * 3)).reshape(b, -1, g, 3)
        local = local - (c[:, :, None, :] @ r).squeeze(2)[:, None]
        return self.rounded_box(local, self.half_ext.to(local), self.radius_.to(local))

    @staticmethod
    def rounded_box(local: Tensor, half: Tensor, radius: Tensor) -> Tensor:
        """Signed distance [...] of points [..., 3] (geom frame) to a box of half extents `half` grown by `radius`."""
        q = local.abs() - half
        qmax = q.amax(-1)
        outside = torch.sqrt((q.clamp_min(0.0) ** 2).sum(-1) + 1e-14)
        return torch.where(qmax > 0, outside, qmax) - radius

    def signed_distance(self, points: Tensor, link_pos: Tensor, link_rot: Tensor) -> Tensor:
        """Signed distance [B, P] of points [B, P, 3] to the union of the geoms (< 0 inside)."""
        return self.typed_distances(points, link_pos, link_rot)[0].min(-1).values

    def typed_distances(self, points: Tensor, link_pos: Tensor, link_rot: Tensor) -> tuple[Tensor, Tensor]:
        """Distances [B, P, G] to the capsules (spheres included), then the boxes, and those geoms' indices [G].

        The capsules' distances use [B, P, G] arithmetic only (no per-geom local frames): about 3x faster than
        `geom_distances`, which frames every point in every geom.
        """
        caps = self._capsule_ids
        boxes = self._box_ids
        c, r = self.frames(link_pos, link_rot)
        out = []
        if len(caps):
            out.append(
                self._capsules(
                    points,
                    c[:, caps],
                    r[:, caps, :, 2],
                    self.half_ext[caps, 2].to(points),
                    self.radius_[caps].to(points),
                )
            )
        if len(boxes):
            cb, rb = c[:, boxes], r[:, boxes]
            b, g = cb.shape[:2]
            local = (points @ rb.permute(0, 2, 1, 3).reshape(b, 3, g * 3)).reshape(b, -1, g, 3)
            local = local - (cb[:, :, None, :] @ rb).squeeze(2)[:, None]
            out.append(self.rounded_box(local, self.half_ext[boxes].to(local), self.radius_[boxes].to(local)))
        return torch.cat(out, dim=-1), torch.cat([caps, boxes])

    @staticmethod
    def _capsules(x: Tensor, centre: Tensor, axis: Tensor, half: Tensor, radius: Tensor) -> Tensor:
        """Capsule distances [B, P, G] with [B, P, G] arithmetic only (dot products by matmul)."""
        a = centre - axis * half[None, :, None]
        ab = axis * (2.0 * half)[None, :, None]
        xa = x @ a.transpose(1, 2)  # [B, P, G]
        xab = x @ ab.transpose(1, 2)
        aa = (a * a).sum(-1)[:, None]  # [B, 1, G]
        aab = (a * ab).sum(-1)[:, None]
        abab = (ab * ab).sum(-1)[:, None].clamp_min(1e-12)
        xx = (x * x).sum(-1, keepdim=True)
        s = xab - aab  # (x - a) . ab
        t = (s / abab).clamp(0.0, 1.0)
        d2 = xx - 2.0 * xa + aa - 2.0 * t * s + t * t * abab
        return torch.sqrt(d2.clamp_min(1e-14)) - radius

    @property
    def _capsule_ids(self) -> Tensor:
        return torch.nonzero((self.half_ext[:, 0] == 0) & (self.half_ext[:, 1] == 0)).squeeze(1)

    @property
    def _box_ids(self) -> Tensor:
        return torch.nonzero((self.half_ext[:, 0] != 0) | (self.half_ext[:, 1] != 0)).squeeze(1)

    def bound_distance(self, points: Tensor, link_pos: Tensor, link_rot: Tensor) -> Tensor:
        """A cheap lower bound [B, P, G] of each geom's distance: distance to its centre minus its bounding radius."""
        c, _ = self.frames(link_pos, link_rot)
        reach = self.half_ext.norm(dim=-1) + self.radius_
        return torch.cdist(points, c) - reach.to(points)

    def nearest_geoms(self, points: Tensor, link_pos: Tensor, link_rot: Tensor, k: int) -> Tensor:
        """Indices [B, P, k] of the k geoms nearest to each point (for `signed_distance_candidates`)."""
        with torch.no_grad():
            d = self.geom_distances(points, link_pos, link_rot)
            k = min(k, d.shape[-1])
            return d.topk(k, dim=-1, largest=False).indices

    def signed_distance_candidates(
        self, points: Tensor, link_pos: Tensor, link_rot: Tensor, candidates: Tensor
    ) -> Tensor:
        """Signed distance [B, P] using only the candidate geoms [B, P, C] of each point."""
        c, r = self.frames(link_pos, link_rot)
        b, p, k = candidates.shape
        flat = candidates.reshape(b, p * k)
        cg = torch.gather(c, 1, flat[..., None].expand(-1, -1, 3)).reshape(b, p, k, 3)
        rg = torch.gather(r.reshape(b, -1, 9), 1, flat[..., None].expand(-1, -1, 9)).reshape(b, p, k, 3, 3)
        # R^T (x - c) elementwise: a batched 3x3 matmul per pair is far slower on CPU.
        local = ((points[:, :, None, :] - cg)[..., :, None] * rg).sum(-2)
        half = self.half_ext.to(local)[candidates]
        rad = self.radius_.to(local)[candidates]
        return self.rounded_box(local, half, rad).min(-1).values


def coarse_object_sdf(obj: ObjectAsset) -> Callable[[Tensor], Tensor]:
    """The object's signed distance as a function of points (distances only), for optimisation loops.

    It used to aim at a grid-only trilinear lookup but, reading a field the SDF never had, always answered
    with the exact query; that query is now fast enough (docs/benchmarks.md), so it is what this returns.
    """
    return lambda points: obj.signed_distance(points)[0]


def link_points(hand: HandModel, link: Tensor, local: Tensor) -> LinkPoints:
    """Points fixed in hand links as a `LinkPoints` (one GEMM per transform)."""
    return LinkPoints(link.to(hand.device), local.to(device=hand.device, dtype=hand.dtype), len(hand.link_names))


class FingerSurfaces:
    """Each finger's collision geometry (its links and their descendants, e.g. fingertip bodies).

    Collision geometry rather than visual meshes: it is what penetration is measured against, and some
    hands' visual fingertips do not reach their fingertip frames.
    """

    def __init__(self, hand: HandModel, sdf: RoundedBoxSDF | None = None) -> None:
        self.sdf = sdf if sdf is not None else RoundedBoxSDF(hand)
        parent = hand.mj_model.body_parentid[1:] - 1
        self.names: list[str] = list(hand.finger_names)
        geom_link = self.sdf.link.cpu().numpy()
        self.geoms: list[Tensor] = []
        for f in hand.config.fingers:
            own = {hand.link_index(ln) for ln in f.links}
            grow = True
            while grow:
                grow = False
                for i, p in enumerate(parent):
                    if p in own and i not in own:
                        own.add(i)
                        grow = True
            g = np.nonzero(np.isin(geom_link, sorted(own)))[0]
            if len(g) == 0:
                raise ValueError(f"hand {hand.name!r}: finger {f.name!r} has no collision geometry")
            self.geoms.append(torch.as_tensor(g, device=self.sdf.link.device))

    def part_distances(
        self, pos: Tensor, rot: Tensor, cloud_points: Tensor, cloud_parts: Tensor, n_parts: int
    ) -> Tensor:
        """Distance [B, F, n_parts] (>= 0) from each finger to each part of per-grasp clouds [B, N, 3]."""
        d_all = self.sdf.geom_distances(cloud_points, pos, rot).clamp_min(0.0)  # [B, N, G]
        b = pos.shape[0]
        out = torch.full((b, len(self.geoms), n_parts), float("inf"), dtype=pos.dtype, device=pos.device)
        for fi, g in enumerate(self.geoms):
            d = d_all[:, :, g].amin(-1)  # [B, N]
            for p in range(n_parts):
                out[:, fi, p] = torch.where(cloud_parts == p, d, torch.full_like(d, float("inf"))).amin(1)
        return out


@dataclass
class ObjectCloud:
    """Surface samples of an object with outward normals and part ids, as torch tensors."""

    points: Tensor
    normals: Tensor
    part_ids: Tensor
    part_names: list[str]

    @classmethod
    def sample(
        cls,
        obj: ObjectAsset,
        n: int,
        seed: int = 0,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> ObjectCloud:
        """n area-uniform samples of obj fixed by seed."""
        p, nr, pid = obj.sample_points(n, seed)
        return cls(
            torch.as_tensor(p, dtype=dtype, device=device),
            torch.as_tensor(nr, dtype=dtype, device=device),
            torch.as_tensor(pid, dtype=torch.long, device=device),
            list(obj.part_names),
        )

    def part_index(self, part: str) -> int:
        """Index of a part name."""
        if part not in self.part_names:
            raise KeyError(f"object has no part {part!r}; parts: {self.part_names}")
        return self.part_names.index(part)

    def part_mask(self, part: str) -> Tensor:
        """Boolean mask [N] of the samples on a part."""
        return self.part_ids == self.part_index(part)

    def part_distances(self, query: Tensor, chunk: int = 4096) -> Tensor:
        """Distance [..., n_parts] from query points [..., 3] to the nearest sample of each part (inf if none)."""
        lead = query.shape[:-1]
        q = query.reshape(-1, 3)
        n_parts = len(self.part_names)
        out = torch.full((q.shape[0], n_parts), float("inf"), dtype=q.dtype, device=q.device)
        for i in range(n_parts):
            m = self.part_ids == i
            if not bool(m.any()):
                continue
            pts = self.points[m]
            rows = []
            for s in range(0, q.shape[0], chunk):
                rows.append(torch.cdist(q[s : s + chunk], pts).amin(1))
            out[:, i] = torch.cat(rows)
        return out.reshape(*lead, n_parts)
