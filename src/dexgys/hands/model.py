"""HandModel: one compiled MuJoCo model serving batched, differentiable kinematics, surfaces and distances."""

from __future__ import annotations

from functools import cached_property

import mujoco
import numpy as np
import torch
import trimesh
from torch import Tensor

from dexgys.hands.collision import CollisionShapes, collision_geom_ids
from dexgys.hands.config import HandConfig, HandConfigError
from dexgys.hands.coupling import Coupling, JointCouplings
from dexgys.hands.kinematics import KinematicTree, split_pose
from dexgys.hands.points import LinkPoints, PointLayout
from dexgys.hands.surface import link_meshes, sample_link_surfaces

SEGMENT_WORDS = {1: ["distal"], 2: ["proximal", "distal"], 3: ["proximal", "middle", "distal"]}


def _farthest_points(x: np.ndarray, k: int) -> np.ndarray:
    """Indices of k farthest-point-sampled rows of x, starting from the row nearest the centroid."""
    if len(x) <= k:
        return np.arange(len(x))
    chosen = [int(np.argmin(((x - x.mean(0)) ** 2).sum(1)))]
    d = ((x - x[chosen[0]]) ** 2).sum(1)
    for _ in range(k - 1):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, ((x - x[i]) ** 2).sum(1))
    return np.array(chosen)


class HandModel:
    """A hand: joint names and limits, link frames, surface points, fingertips, contact anchors, distances.

    Poses are [B, 6 + J] = [t (3, m), axis-angle (3, rad), q (J, rad)] of the root body; world = R p + t.
    """

    def __init__(
        self,
        cfg: HandConfig,
        spec: mujoco.MjSpec,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.config = cfg
        self.name = cfg.name
        self.device = torch.device(device)
        self.dtype = dtype
        self.mjcf: str = spec.to_xml()
        self.mj_model: mujoco.MjModel = spec.compile()
        m = self.mj_model
        mj_joints = [m.joint(i).name for i in range(m.njnt)]
        if cfg.joint_order:
            if sorted(cfg.joint_order) != sorted(mj_joints):
                raise HandConfigError(
                    f"{cfg.source}: joint_order {list(cfg.joint_order)} does not name the model's joints {mj_joints}"
                )
            self.joint_names = list(cfg.joint_order)
        else:
            self.joint_names = mj_joints
        self.link_names = [m.body(i).name for i in range(1, m.nbody)]
        self._link_index = {n: i for i, n in enumerate(self.link_names)}
        jid = [m.joint(n).id for n in self.joint_names]
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jid])
        rng = torch.tensor(m.jnt_range[jid], dtype=dtype, device=self.device)
        self.joint_limits: tuple[Tensor, Tensor] = (rng[:, 0].contiguous(), rng[:, 1].contiguous())
        self.couplings = self._build_couplings(m.jnt_range[jid])
        self.kinematics = KinematicTree(m, self.joint_names).to(self.device)
        self.shapes = CollisionShapes(m).to(self.device)
        self._build_fingertips()
        self._build_penetration()
        self._build_anchors()
        self._build_keypoints()
        self._surface_cache: dict[tuple[int, int], tuple[LinkPoints, Tensor]] = {}

    # ----- set-up -------------------------------------------------------------------------------------------
    def link_index(self, name: str) -> int:
        """Index of a link in `link_names`."""
        try:
            return self._link_index[name]
        except KeyError:
            raise HandConfigError(f"{self.config.source}: hand {self.name!r} has no link {name!r}") from None

    def _const(self, x) -> Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=torch.float64, device=self.device)

    def _site(self, name: str) -> tuple[int, np.ndarray]:
        try:
            s = self.mj_model.site(name)
        except KeyError:
            raise HandConfigError(f"{self.config.source}: hand {self.name!r} has no site {name!r}") from None
        return int(self.mj_model.site_bodyid[s.id]) - 1, self.mj_model.site_pos[s.id].copy()

    def _build_couplings(self, ranges: np.ndarray) -> JointCouplings:
        out = []
        for joints, coef, rng in self.config.couplings:
            missing = [j for j in joints if j not in self.joint_names]
            if missing:
                raise HandConfigError(f"{self.config.source}: couplings name unknown joints {missing}")
            lo_a, hi_a = (float(x) for x in ranges[self.joint_names.index(joints[0])])
            lo_b, hi_b = (float(x) for x in ranges[self.joint_names.index(joints[1])])
            out.append(Coupling(joints, coef, rng, ((lo_a, hi_a), (lo_b, hi_b))))
        return JointCouplings(tuple(out), self.joint_names)

    def _build_fingertips(self) -> None:
        links, offs = [], []
        for f in self.config.fingers:
            if f.tip_site:
                link, off = self._site(f.tip_site)
            else:
                assert f.tip_link is not None  # the hand config requires tip_link or tip_site
                link, off = self.link_index(f.tip_link), np.array(f.tip_offset)
            links.append(link)
            offs.append(off)
        self.finger_names = [f.name for f in self.config.fingers]
        self._tip_link = torch.tensor(links, dtype=torch.long, device=self.device)
        self._tip_off = self._const(offs)

    def _finger_links(self) -> list[tuple[str, str, int]]:
        """(finger, segment word, link index) for every finger link, base to tip."""
        out = []
        for f in self.config.fingers:
            words = SEGMENT_WORDS.get(len(f.links), [f"segment {i + 1}" for i in range(len(f.links))])
            for w, ln in zip(words, f.links):
                out.append((f.name, w, self.link_index(ln)))
        return out

    def _build_penetration(self) -> None:
        pen = self.config.penetration
        radius = float(pen.get("radius", 0.01))
        links, offs = [], []
        if pen.get("mode", "explicit") == "explicit":
            for kp in pen.get("keypoints", []):
                links.append(self.link_index(kp["link"]))
                offs.append(kp["offset"])
        else:
            m = self.mj_model
            cg = collision_geom_ids(m)
            for _, _, link in self._finger_links():
                g = cg[m.geom_bodyid[cg] == link + 1]
                if len(g):
                    links.append(link)
                    offs.append(m.geom_pos[g].mean(0))
        if len(links) < 2:
            raise HandConfigError(f"{self.config.source}: need at least two penetration keypoints")
        link_t = torch.tensor(links, dtype=torch.long)
        n = len(links)
        mask = ~torch.eye(n, dtype=torch.bool)
        mask &= torch.triu(torch.ones(n, n, dtype=torch.bool), diagonal=1)
        mask &= link_t[:, None] != link_t[None, :]
        if pen.get("exclude_adjacent", False):
            parent = self.mj_model.body_parentid[1:] - 1
            adj = torch.tensor([[parent[a] == b or parent[b] == a for b in links] for a in links], dtype=torch.bool)
            mask &= ~adj
        self._pen_link = link_t.to(self.device)
        self._pen_off = self._const(offs)
        self._pen_mask = mask.to(self.device)
        self.penetration_radius = radius

    def _build_anchors(self) -> None:
        cfg = self.config.contact_anchors
        links, offs, fingers, segments = [], [], [], []
        segment_of = {link: (f, w) for f, w, link in self._finger_links()}
        for p in self.config.palm_links:
            segment_of.setdefault(self.link_index(p), ("palm", "palm"))
        if cfg.get("mode", "sampled") == "explicit":
            for entry in cfg.get("points", []):
                link = self.link_index(entry["link"])
                f, w = segment_of.get(link, ("palm", "palm"))
                for off in entry["offsets"]:
                    links.append(link)
                    offs.append(off)
                    fingers.append(f)
                    segments.append(w)
        else:
            per_link = int(cfg.get("per_link", 10))
            min_cos = float(cfg.get("min_cos", 0.5))
            meshes = link_meshes(self.mj_model, visual=False)
            normal = np.asarray(self.config.palm_normal, dtype=np.float64)
            pos, rot = self.forward_kinematics(self.open_pose(1, dtype=torch.float64))
            for link, (f, w) in segment_of.items():
                if link not in meshes:
                    continue
                ids, pts, nrm = sample_link_surfaces({link: meshes[link]}, 400, seed=link)
                r = rot[0, link].cpu().numpy()
                facing = (nrm @ r.T) @ normal
                # Only the outer surface: drop samples buried in an overlapping geom of the union.
                world = torch.as_tensor(pts @ r.T + pos[0, link].cpu().numpy(), device=self.device)[None]
                depth = self.shapes.signed_distance(world, pos, rot)[0].cpu().numpy()
                facing = np.where(depth > -5e-4, facing, -np.inf)
                keep = facing > min_cos
                if keep.sum() < per_link:
                    keep = facing >= np.sort(facing)[-per_link]
                sel = _farthest_points(pts[keep], per_link)
                for off in pts[keep][sel]:
                    links.append(link)
                    offs.append(off)
                    fingers.append(f)
                    segments.append(w)
        self._anchor_link = torch.tensor(links, dtype=torch.long, device=self.device)
        self._anchor_off = self._const(offs)
        self.anchor_fingers: list[str] = fingers
        self.anchor_segments: list[str] = segments
        words = {f.name: f.words for f in self.config.fingers}
        self.anchor_labels: list[str] = [
            "palm" if f == "palm" else f"{words[f]} {s}" for f, s in zip(fingers, segments)
        ]

    def _build_keypoints(self) -> None:
        if not self.config.keypoint_sites:
            self._kp_link = None
            return
        pairs = [self._site(s) for s in self.config.keypoint_sites]
        self._kp_link = torch.tensor([p[0] for p in pairs], dtype=torch.long, device=self.device)
        self._kp_off = self._const([p[1] for p in pairs])

    # ----- basic facts --------------------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """Number of hand joints J (the pose has 6 + J numbers)."""
        return len(self.joint_names)

    def open_pose(self, batch: int = 1, dtype: torch.dtype | None = None) -> Tensor:
        """The canonical open pose at the origin, [batch, 6 + J]."""
        q = np.zeros(self.dof)
        for name, v in self.config.open_pose.items():
            if name not in self.joint_names:
                raise HandConfigError(f"{self.config.source}: open_pose names unknown joint {name!r}")
            q[self.joint_names.index(name)] = v
        lo, hi = (x.cpu().numpy() for x in self.joint_limits)
        q = np.clip(q, lo, hi)
        pose = np.concatenate([np.zeros(6), q])
        return torch.tensor(pose, dtype=dtype or self.dtype, device=self.device).expand(batch, -1).clone()

    def random_pose(
        self, batch: int, generator: torch.Generator | None = None, root: bool = True, dtype: torch.dtype | None = None
    ) -> Tensor:
        """Joint angles uniform within limits; with `root`, a random rotation and a translation within 10 cm."""
        dtype = dtype or self.dtype
        lo, hi = (x.to(dtype) for x in self.joint_limits)
        u = torch.rand(batch, self.dof, generator=generator, dtype=dtype, device=self.device)
        q = lo + u * (hi - lo)
        if root:
            t = (torch.rand(batch, 3, generator=generator, dtype=dtype, device=self.device) - 0.5) * 0.2
            axis = torch.randn(batch, 3, generator=generator, dtype=dtype, device=self.device)
            axis = axis / axis.norm(dim=-1, keepdim=True)
            ang = torch.rand(batch, 1, generator=generator, dtype=dtype, device=self.device) * torch.pi
            aa = axis * ang
        else:
            t = torch.zeros(batch, 3, dtype=dtype, device=self.device)
            aa = torch.zeros(batch, 3, dtype=dtype, device=self.device)
        return torch.cat([t, aa, q], dim=1)

    def clamp_joints(self, q: Tensor) -> Tensor:
        """Joint angles clamped into the limits."""
        lo, hi = (x.to(q.dtype) for x in self.joint_limits)
        return torch.maximum(torch.minimum(q, hi), lo)

    def couple(self, pose: Tensor) -> Tensor:
        """Poses [B, 6 + J] mapped onto the hand's joint couplings (unchanged for a hand without any)."""
        if not len(self.couplings):
            return pose
        return torch.cat([pose[:, :6], self.couplings.project(self.clamp_joints(pose[:, 6:]))], 1)

    def coupling_error(self, pose: Tensor) -> Tensor:
        """Per pose, the largest change (rad) `couple` makes to a coupled joint: [B] (0 for a coupled pose)."""
        if not len(self.couplings):
            return torch.zeros(pose.shape[0], dtype=pose.dtype, device=pose.device)
        return self.couplings.angle_error(self.clamp_joints(pose[:, 6:])).amax(-1)

    # ----- kinematics ---------------------------------------------------------------------------------------
    def forward_kinematics(self, pose: Tensor) -> tuple[Tensor, Tensor]:
        """World positions [B, L, 3] and rotations [B, L, 3, 3] of every link, root first."""
        t, r, q = split_pose(pose, self.dof)
        return self.kinematics(q, r, t)

    @staticmethod
    def transform_points(link: Tensor, local: Tensor, pos: Tensor, rot: Tensor) -> Tensor:
        """Points fixed in links (ids [N], coordinates [N, 3]) to the world: [B, N, 3]."""
        local = local.to(pos.dtype)
        return (rot[:, link] @ local[None, :, :, None]).squeeze(-1) + pos[:, link]

    def _points(self, link: Tensor, off: Tensor, pose: Tensor) -> Tensor:
        pos, rot = self.forward_kinematics(pose)
        return self.transform_points(link, off, pos, rot)

    def surface_samples(self, n: int = 1024, seed: int = 0) -> tuple[Tensor, Tensor, Tensor]:
        """The fixed surface samples (link ids [n], local points [n, 3], local normals [n, 3]) for (n, seed)."""
        pts, nrm = self._surface(n, seed)
        return pts.link, pts.local, nrm

    def _surface(self, n: int, seed: int) -> tuple[LinkPoints, Tensor]:
        key = (n, seed)
        if key not in self._surface_cache:
            ids, pts, nrm = sample_link_surfaces(self.surface_meshes, n, seed)
            link = torch.tensor(ids, dtype=torch.long, device=self.device)
            self._surface_cache[key] = (LinkPoints(link, self._const(pts), len(self.link_names)), self._const(nrm))
        return self._surface_cache[key]

    @cached_property
    def surface_meshes(self) -> dict[int, trimesh.Trimesh]:
        """Link index -> the link's surface mesh in its own frame (visual geoms where it has them); built once."""
        return link_meshes(self.mj_model, visual=True)

    def surface_points(self, pose: Tensor, n: int = 1024, seed: int = 0, return_normals: bool = False):
        """n surface points per pose [B, n, 3], spread over links in proportion to area, fixed by `seed`."""
        pts, nrm = self._surface(n, seed)
        pos, rot = self.forward_kinematics(pose)
        world = pts.transform(pos, rot)
        if not return_normals:
            return world
        return world, pts.rotate(rot, nrm)

    def fingertips(self, pose: Tensor) -> Tensor:
        """Fingertip points [B, F, 3], in the order of `finger_names`."""
        return self._points(self._tip_link, self._tip_off, pose)

    def contact_anchors(self, pose: Tensor) -> Tensor:
        """Contact anchor points [B, A, 3]; `anchor_labels`, `anchor_fingers`, `anchor_segments` describe them."""
        return self._points(self._anchor_link, self._anchor_off, pose)

    @property
    def anchor_layout(self) -> PointLayout:
        """The contact anchors as points of their links (the rows of `contact_anchors`)."""
        return PointLayout(self._anchor_link, self._anchor_off)

    @property
    def fingertip_layout(self) -> PointLayout:
        """The fingertips as points of their links (the rows of `fingertips`)."""
        return PointLayout(self._tip_link, self._tip_off)

    @property
    def penetration_layout(self) -> PointLayout:
        """The self-penetration keypoints as points of their links (the rows of `penetration_keypoints`)."""
        return PointLayout(self._pen_link, self._pen_off)

    @property
    def penetration_pair_mask(self) -> Tensor:
        """Which keypoint pairs [K, K] (bool) count in `self_penetration`: i < j, on different links.

        With the config's `exclude_adjacent`, pairs on a parent link and its child are left out as well.
        """
        return self._pen_mask

    @property
    def anchor_links(self) -> list[str]:
        """The link each contact anchor is fixed to."""
        return [self.link_names[i] for i in self._anchor_link.tolist()]

    def penetration_keypoints(self, pose: Tensor) -> Tensor:
        """Self-penetration keypoints [B, K, 3] (spheres of radius `penetration_radius`)."""
        return self._points(self._pen_link, self._pen_off, pose)

    def keypoints(self, pose: Tensor) -> Tensor:
        """Named keypoints [B, K, 3] (for `human`: MANO's 21, wrist first)."""
        if self._kp_link is None:
            raise AttributeError(f"hand {self.name!r} defines no keypoint_sites")
        return self._points(self._kp_link, self._kp_off, pose)

    # ----- distances ----------------------------------------------------------------------------------------
    def signed_distance(self, points: Tensor, pose: Tensor) -> Tensor:
        """Signed distance [B, P] from points [B, P, 3] to the hand's collision geometry (< 0 inside)."""
        if points.ndim != 3 or points.shape[-1] != 3 or points.shape[0] != pose.shape[0]:
            raise ValueError(f"points must be [B, P, 3] with B = {pose.shape[0]}, got {tuple(points.shape)}")
        pos, rot = self.forward_kinematics(pose)
        return self.shapes.signed_distance(points.to(pos.dtype), pos, rot)

    def self_penetration(self, pose: Tensor) -> Tensor:
        """Sum over keypoint pairs of max(0, 2r - d) [B]: DexGYS's self-penetration energy (metres)."""
        return self.self_penetration_from_points(self.penetration_keypoints(pose))

    def self_penetration_from_points(self, keypoints: Tensor) -> Tensor:
        """`self_penetration` [B] of penetration keypoints [B, K, 3] already in the world (the one formula).

        For optimisation loops that move the keypoints with link frames they have already computed.
        """
        diff = keypoints[:, :, None] - keypoints[:, None]
        d = torch.sqrt((diff * diff).sum(-1) + 1e-12)
        e = torch.relu(2.0 * self.penetration_radius - d)
        return (e * self._pen_mask.to(e.dtype)).sum((1, 2))

    def qpos(self, pose: Tensor) -> np.ndarray:
        """MuJoCo qpos vectors [B, nq] (joint angles only; the root is fixed in mj_model)."""
        q = pose[:, 6:].detach().cpu().double().numpy()
        out = np.zeros((q.shape[0], self.mj_model.nq))
        out[:, self.qpos_adr] = q
        return out

    def __repr__(self) -> str:
        return f"HandModel({self.name!r}, dof={self.dof}, links={len(self.link_names)}, device={self.device})"
