"""Batched, differentiable forward kinematics derived from a compiled MuJoCo model.

Bodies are processed level by level (all bodies of one tree depth in one batched step), so the number of
sequential steps is the tree depth rather than the number of links.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from torch import Tensor

from dexgys.geometry.rotations import axis_angle_to_matrix


class KinematicTree(torch.nn.Module):
    """Forward kinematics of the bodies of `model` below the world (root body fixed at the origin)."""

    # Buffers registered in __init__, in level order; declared so their type is Tensor, not Tensor | Module.
    off_pos: Tensor  # [L, 3] float64
    off_rot: Tensor  # [L, 3, 3]
    rot_b: Tensor  # [L, 3, 3]
    rot_c: Tensor  # [L, 3, 3]
    k1: Tensor  # [S, L, 3, 3]
    k2: Tensor  # [S, L, 3, 3]
    anchor: Tensor  # [S, L, 3]
    slot: Tensor  # [L, S] long
    inverse: Tensor  # [L] long

    def __init__(self, model: mujoco.MjModel, joint_names: list[str]) -> None:
        super().__init__()
        nb = model.nbody - 1  # links = bodies except the world
        parent = model.body_parentid[1:].astype(np.int64) - 1  # -1 = world
        if parent[0] != -1 or (parent[1:] < 0).any():
            raise ValueError("the model must have a single root body under the world")
        jtypes = model.jnt_type
        if np.any(jtypes != mujoco.mjtJoint.mjJNT_HINGE):
            bad = [model.joint(i).name for i in np.nonzero(jtypes != mujoco.mjtJoint.mjJNT_HINGE)[0]]
            raise ValueError(f"only hinge joints are supported, got other types for {bad}")
        if model.body_jntnum[1] != 0:
            raise ValueError("the root body must not carry joints (the pose's root transform replaces them)")
        name_to_jid = {model.joint(i).name: i for i in range(model.njnt)}
        col = np.empty(model.njnt, dtype=np.int64)  # column of q feeding each MuJoCo joint
        for c, name in enumerate(joint_names):
            col[name_to_jid[name]] = c
        max_j = int(model.body_jntnum[1:].max()) if nb else 0
        njs = max(max_j, 1)
        # slot[b, k] = column of q of the k-th joint of link b, or J (a zero column) where it has fewer joints.
        slot = np.full((nb, njs), model.njnt, dtype=np.int64)
        off_rot = np.zeros((nb, 3, 3))
        for b in range(nb):
            mujoco.mju_quat2Mat(off_rot[b].reshape(9), model.body_quat[b + 1])
        # Per joint slot: Rodrigues' constants K and K^2 of the axis, and the anchor point.
        k1 = np.zeros((njs, nb, 3, 3))
        k2 = np.zeros((njs, nb, 3, 3))
        anchor = np.zeros((njs, nb, 3))
        for b in range(nb):
            adr, num = model.body_jntadr[b + 1], model.body_jntnum[b + 1]
            for k in range(num):
                j = adr + k
                slot[b, k] = col[j]
                a = model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j])
                kk = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
                k1[k, b], k2[k, b] = kk, kk @ kk
                anchor[k, b] = model.jnt_pos[j]
        # The first joint is folded into the body offset: R_off (I + s K + c K^2) = A + s B + c C.
        depth = np.zeros(nb, dtype=np.int64)
        for b in range(1, nb):
            depth[b] = depth[parent[b]] + 1
        levels = [np.nonzero(depth == d)[0] for d in range(int(depth.max()) + 1)]
        order = np.concatenate(levels)
        inverse = np.empty(nb, dtype=np.int64)
        inverse[order] = np.arange(nb)
        pos_in_level = np.empty(nb, dtype=np.int64)
        for lv in levels:
            pos_in_level[lv] = np.arange(len(lv))
        # Constants are stored in level order, so that each level is a contiguous slice.
        self.n_links = nb
        self.max_joints_per_body = max_j
        self.has_anchor = bool(np.abs(anchor).max() > 0)
        o = order
        self.register_buffer("off_pos", torch.tensor(model.body_pos[1:][o], dtype=torch.float64))
        self.register_buffer("off_rot", torch.tensor(off_rot[o]))
        self.register_buffer("rot_b", torch.tensor(np.einsum("bij,bjk->bik", off_rot, k1[0])[o]))
        self.register_buffer("rot_c", torch.tensor(np.einsum("bij,bjk->bik", off_rot, k2[0])[o]))
        self.register_buffer("k1", torch.tensor(k1[:, o]))
        self.register_buffer("k2", torch.tensor(k2[:, o]))
        self.register_buffer("anchor", torch.tensor(anchor[:, o]))
        self.register_buffer("slot", torch.tensor(slot[o], dtype=torch.long))
        self.register_buffer("inverse", torch.tensor(inverse, dtype=torch.long))
        bounds = np.cumsum([0] + [len(lv) for lv in levels])
        self._slices = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        # Parent of each body of level d, as an index into level d-1 (None where all share one parent).
        parents = []
        for lv in levels[1:]:
            par = pos_in_level[parent[lv]]
            parents.append(None if np.all(par == par[0]) else torch.tensor(par, dtype=torch.long))
        self._shared_parent = [int(pos_in_level[parent[lv]][0]) for lv in levels[1:]]
        self._level_parent = parents
        self._cast: dict[tuple[torch.dtype, torch.device], dict[str, Tensor]] = {}

    def _apply(self, fn, recurse=True):  # keep the plain index lists on the module's device
        super()._apply(fn, recurse)
        dev = self.off_pos.device
        self._level_parent = [None if t is None else t.to(dev) for t in self._level_parent]
        self._cast = {}
        return self

    def _consts(self, dtype: torch.dtype) -> dict[str, Tensor]:
        key = (dtype, self.off_pos.device)
        if key not in self._cast:
            names = ("off_pos", "off_rot", "rot_b", "rot_c", "k1", "k2", "anchor")
            self._cast[key] = {n: getattr(self, n).to(dtype) for n in names}
        return self._cast[key]

    def local_transforms(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Each link's transform relative to its parent, in level order: (R [B, L, 3, 3], t [B, L, 3])."""
        c = self._consts(q.dtype)
        pad = torch.cat([q, torch.zeros_like(q[:, :1])], dim=1)  # column J -> angle 0 (identity)
        ang = pad.index_select(1, self.slot.reshape(-1)).reshape(q.shape[0], *self.slot.shape)  # [B, L, S]
        s, vc = torch.sin(ang), 1.0 - torch.cos(ang)
        r = c["off_rot"] + s[:, :, 0, None, None] * c["rot_b"] + vc[:, :, 0, None, None] * c["rot_c"]
        t = c["off_pos"].expand(q.shape[0], -1, -1)
        if self.has_anchor:  # rotation about an anchor p: t += R_off (p - R_j p)
            rj = s[:, :, 0, None, None] * c["k1"][0] + vc[:, :, 0, None, None] * c["k2"][0]
            t = t - (c["off_rot"] @ (rj @ c["anchor"][0][..., None])).squeeze(-1)
        for k in range(1, self.slot.shape[1]):
            eye = torch.eye(3, dtype=q.dtype, device=q.device)
            rk = eye + s[:, :, k, None, None] * c["k1"][k] + vc[:, :, k, None, None] * c["k2"][k]
            if self.has_anchor:
                tk = c["anchor"][k] - (rk @ c["anchor"][k][..., None]).squeeze(-1)
                t = t + (r @ tk[..., None]).squeeze(-1)
            r = r @ rk
        return r, t

    def forward(self, q: Tensor, root_rot: Tensor, root_pos: Tensor) -> tuple[Tensor, Tensor]:
        """World positions [B, L, 3] and rotations [B, L, 3, 3] of all links, root first (MuJoCo body order)."""
        lr, lt = self.local_transforms(q)
        r = (root_rot @ lr[:, 0])[:, None]
        t = (root_pos + (root_rot @ lt[:, 0, :, None]).squeeze(-1))[:, None]
        rs, ts = [r], [t]
        for (a, b), par, shared in zip(self._slices[1:], self._level_parent, self._shared_parent):
            # Parents all sit in the previous level; a level with one common parent needs no gather.
            if par is None:
                pr, pt = r[:, shared : shared + 1], t[:, shared : shared + 1]
            else:
                pr, pt = r.index_select(1, par), t.index_select(1, par)
            r = pr @ lr[:, a:b]
            t = pt + (pr @ lt[:, a:b, :, None]).squeeze(-1)
            rs.append(r)
            ts.append(t)
        return torch.cat(ts, dim=1).index_select(1, self.inverse), torch.cat(rs, dim=1).index_select(1, self.inverse)


def split_pose(pose: Tensor, dof: int) -> tuple[Tensor, Tensor, Tensor]:
    """[B, 6 + J] -> (translation [B, 3], root rotation matrix [B, 3, 3], joint angles [B, J])."""
    if pose.ndim != 2 or pose.shape[1] != 6 + dof:
        raise ValueError(f"pose must have shape [B, {6 + dof}] (t, axis-angle, {dof} joints), got {tuple(pose.shape)}")
    return pose[:, :3], axis_angle_to_matrix(pose[:, 3:6]), pose[:, 6:]
