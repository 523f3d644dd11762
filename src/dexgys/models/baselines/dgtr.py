"""DGTR (Xu et al., 2024): set prediction of Q grasps per condition, Hungarian matching, dynamic-static matching.

Following the public code (iSEE-Laboratory/DGTR @d7fdf96):
- a transformer decoder refines Q = 16 learnt queries with self-attention among them and cross-attention to the
  condition (config/dgtr.yaml L61-75); here IDGC's `PoseDecoder` (no time input) over the Q query tokens, with the
  object and text tokens concatenated as its context (the paper's App.);
- matching (model/loss/matcher.py L17-54): per condition, scipy's `linear_sum_assignment` on the cost
  1 x L1(joints) + 2 x L1(translation) + 2 x rotation (config L101-105); queries left without a target are
  not trained. The release's rotation cost for quaternions is 1 - |<q, q'>| (L132-140; its loop in L25-29 calls the
  rotation cost twice, the second time without the rotation type, so it is always the quaternion cost); here the
  rotation cost is the geodesic angle / pi between the rotations the normalised poses encode;
- loss on the matched pairs (model/loss/grasp_loss.py L208-275, L343, config L106-113): Huber (delta 1) on the
  normalised translation, joints and rotation, 10 each, + 1 hand chamfer + 10 self-penetration; object
  penetration 0 (config/dgtr.yaml L112) and 50 in the last phase (config/dgtr_pen.yaml L112);
- dynamic-static matching training (README L79-100; grasp_loss.py L29-57): dynamic (a fresh Hungarian match every
  step) for the first phase, then static: each target set keeps the assignment it last had in the dynamic phase
  (the release saves them to a JSON file at epoch 15 and reloads them), then static with the penetration loss.
  Here the phases are step counts (`static_after`, `pen_after`, or shares of the run's steps,
  `static_fraction`, `pen_fraction`), the assignments a buffer (`assignment`, one row
  per training target set, `groups` rows), so checkpoints and resumes carry them.
Targets: the ground-truth grasps of the condition's (object, intent) group (`GroupedTargets`), padded. DexGYSNet has
a few per group (2.5 on average in the default build, against DGTR's hundreds per DexGraspNet object), so with
`fill_targets` a set smaller than Q is repeated to Q before matching: otherwise most queries would never train.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import Tensor, nn
from torch.utils.data import Dataset

from dexgys.geometry import rotation_angle
from dexgys.models.baselines.common import (
    Checkpointable,
    ConditionEncoders,
    EncoderFields,
    GraspLossFields,
    grasp_terms,
    no_guidance,
    pick,
    total,
)
from dexgys.models.blocks import PoseDecoder
from dexgys.models.pose import PoseCodec

if TYPE_CHECKING:
    from dexgys.hands import HandModel


@dataclass
class DGTRConfig(EncoderFields, GraspLossFields):
    """DGTR: the release's 16 queries, cost and loss weights; IDGC's decoder sizes."""

    queries: int = 16
    width: int = 512
    depth: int = 4
    heads: int = 8
    dim_head: int = 64
    dropout: float = 0.1
    resblock_dropout: float = 0.0
    ff_mult: float = 2.0
    cost_translation: float = 2.0
    cost_joints: float = 1.0
    cost_rotation: float = 2.0
    w_translation: float = 10.0
    w_joints: float = 10.0
    w_rotation: float = 10.0
    w_para: float = 0.0  # the release has no MSE term (its Huber terms above take its place)
    w_cmap: float = 0.0
    w_obj_pen: float = 50.0  # applied from `pen_after` on (dgtr_pen.yaml)
    fill_targets: bool = True  # a set of K < Q targets is repeated to Q before matching, so every query trains
    groups: int = 0  # training target sets (filled in by the training run); 0: dynamic only
    static_after: int = 0  # training steps of dynamic matching before static matching (0: never static)
    pen_after: int = 0  # training steps before object penetration joins the loss (0: from the start)
    static_fraction: float = 0.0  # > 0: static_after = this share of the run's steps (set by the training run)
    pen_fraction: float = 0.0  # > 0: pen_after = this share of the run's steps


def hungarian(cost: Tensor) -> tuple[Tensor, Tensor]:
    """Minimum-cost assignment of a [Q, K] cost: (query indices, target indices), min(Q, K) pairs each."""
    rows, cols = linear_sum_assignment(cost.detach().double().cpu().numpy())
    return torch.as_tensor(rows, dtype=torch.long), torch.as_tensor(cols, dtype=torch.long)


class DGTR(Checkpointable, nn.Module):
    """Q grasps per (cloud, sentence) in one pass, trained against the condition's set of target grasps."""

    # Registered buffers: the stored query-to-target assignment per group [G, Q] (-1: none yet), training steps.
    assignment: Tensor
    steps_done: Tensor

    def __init__(self, cfg: DGTRConfig, hand: HandModel, text_model_dir: str | None = None) -> None:
        nn.Module.__init__(self)
        if hand.name != cfg.hand:
            raise ValueError(f"config is for hand {cfg.hand!r}, got {hand.name!r}")
        if cfg.queries < 1 or cfg.groups < 0:
            raise ValueError(f"queries must be >= 1 and groups >= 0, got {cfg.queries}, {cfg.groups}")
        self.cfg = cfg
        self.hand = hand
        self.codec = PoseCodec(hand, cfg.rotation, cfg.t_scale)
        self.cond = ConditionEncoders(cfg, text_model_dir)
        self.query = nn.Parameter(0.5 * torch.randn(cfg.queries, self.codec.dim))
        self.decoder = PoseDecoder(
            self.codec.dim,
            self.cond.width,
            cfg.width,
            cfg.depth,
            cfg.heads,
            cfg.dim_head,
            cfg.dropout,
            cfg.resblock_dropout,
            cfg.ff_mult,
            time=False,
        )
        self.register_buffer("assignment", torch.full((cfg.groups, cfg.queries), -1, dtype=torch.long))
        self.register_buffer("steps_done", torch.zeros((), dtype=torch.long))

    @property
    def text_encoder(self) -> nn.Module:
        """The text encoder (the generator reads its token limit)."""
        return self.cond.text_encoder

    def predict(self, points: Tensor, sentences: Sequence[str]) -> Tensor:
        """Normalised poses [B, Q, D] of every query."""
        cond = self.cond(points, sentences)
        q = self.query[None].expand(points.shape[0], -1, -1)
        return self.decoder(q, None, cond.tokens, cond.pad_mask)

    def cost(self, x: Tensor, y: Tensor) -> Tensor:
        """Matching cost [Q, K] between normalised poses x [Q, D] and y [K, D]."""
        s = self.codec.slices()
        cfg = self.cfg
        c = cfg.cost_translation * torch.cdist(x[:, s["translation"]], y[:, s["translation"]], p=1)
        c = c + cfg.cost_joints * torch.cdist(x[:, s["joints"]], y[:, s["joints"]], p=1)
        r = rotation_angle(self.codec.rotation_matrix(x)[:, None], self.codec.rotation_matrix(y)[None])
        return c + cfg.cost_rotation * r / math.pi

    @torch.no_grad()
    def match(self, x: Tensor, targets: Tensor, mask: Tensor) -> Tensor:
        """Per condition, the target index of each query ([B, Q] long, -1 = unmatched) by Hungarian matching.

        x [B, Q, D] normalised predictions, targets [B, K, D] normalised, mask [B, K] True = a real target.
        """
        out = torch.full(x.shape[:2], -1, dtype=torch.long)
        q = x.shape[1]
        for b in range(x.shape[0]):
            real = torch.nonzero(mask[b].cpu()).squeeze(-1)
            if len(real) == 0:
                continue
            if self.cfg.fill_targets and len(real) < q:
                real = real.repeat(-(-q // len(real)))  # each target ceil(Q/K) times: every query gets one
            rows, cols = hungarian(self.cost(x[b], targets[b, real.to(targets.device)]))
            out[b, rows] = real[cols]
        return out.to(x.device)

    def loss(self, batch: dict[str, Any], generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """Matched-pair loss of a batch with `targets` [B, K, 6+J], `target_mask` [B, K] and `group` [B]."""
        cfg = self.cfg
        points = batch["points"]
        x = self.predict(points, list(batch["guidance"]))
        y = self.codec.encode(batch["targets"])
        mask = batch["target_mask"].to(torch.bool)
        step = int(self.steps_done)
        groups = batch.get("group")
        static = (
            self.training
            and cfg.groups > 0
            and cfg.static_after > 0
            and step >= cfg.static_after
            and groups is not None
        )
        assign = self.match(x, y, mask)
        if self.training and cfg.groups > 0 and groups is not None:
            g = groups.to(self.assignment.device).long()
            if static:
                stored = self.assignment[g]
                have = (stored >= 0).any(dim=1)  # a set never seen in the dynamic phase keeps dynamic matching
                assign = torch.where(have[:, None], stored.to(assign.device), assign)
            else:
                self.assignment[g] = assign.to(self.assignment.device)
        b_idx, q_idx = torch.nonzero(assign >= 0, as_tuple=True)
        t_idx = assign[b_idx, q_idx]
        xm, ym = x[b_idx, q_idx], y[b_idx, t_idx]
        s = self.codec.slices()
        terms = {
            name: F.huber_loss(xm[:, s[key]], ym[:, s[key]], reduction="none", delta=1.0).sum(-1).mean()
            for name, key in (("translation", "translation"), ("joints", "joints"), ("rotation", "rotation"))
        }
        weights = {"translation": cfg.w_translation, "joints": cfg.w_joints, "rotation": cfg.w_rotation}
        pen = cfg.w_obj_pen if (not self.training or step >= cfg.pen_after) else 0.0
        extra, w = grasp_terms(
            self.hand,
            cfg,
            xm,
            ym,
            self.codec.decode(xm),
            batch["targets"][b_idx, t_idx],
            points[b_idx],
            obj_pen_weight=pen,
        )
        terms.update(extra)
        weights.update(w)
        terms["loss"] = total(terms, {k: v for k, v in weights.items() if v})
        terms["matched"] = torch.tensor(float(len(b_idx)) / max(1, x.shape[0]), device=x.device)
        if self.training:
            self.steps_done += 1
        return terms

    @torch.no_grad()
    def sample(
        self,
        points: Tensor,
        sentences: Sequence[str],
        n: int = 1,
        sampler: str = "ddim",
        steps: int | None = None,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        clip_x0: bool | None = None,
        guidance_scale: float = 1.0,
    ) -> Tensor:
        """n of the Q predicted grasps per (cloud, sentence), picked by a seeded permutation: [B, n, 6+J].

        The diffusion arguments do not apply and are ignored. n > Q repeats queries (each once before any twice).
        """
        no_guidance("DGTR", guidance_scale)
        was_training = self.training
        self.eval()
        try:
            x = self.predict(points, sentences)
        finally:
            self.train(was_training)
        idx = torch.stack([pick(n, self.cfg.queries, generator) for _ in range(x.shape[0])]).to(x.device)
        chosen = torch.gather(x, 1, idx[..., None].expand(-1, -1, x.shape[-1]))
        return self.codec.decode(chosen)


DGTR.config_cls = DGTRConfig


class GroupedTargets(Dataset):
    """Items of `base` (indices `indices`) with the ground-truth set of their (object, intent) group.

    Adds `targets` [K, 6+J] (the group's grasps among the same indices, padded with the first to the largest
    group's K), `target_mask` [K] and `group` (the group's row, in sorted key order).
    """

    def __init__(self, base: Any, indices: Sequence[int] | None = None, max_targets: int = 0) -> None:
        self.base = base
        self.indices = list(range(len(base))) if indices is None else [int(i) for i in indices]
        recs = base.records
        keys: dict[tuple, list[int]] = {}
        for i in self.indices:
            keys.setdefault((recs[i].obj_id, recs[i].action_id), []).append(i)
        self.keys = sorted(keys)
        self.group_of = {k: g for g, k in enumerate(self.keys)}
        self.members = {k: v for k, v in keys.items()}
        biggest = max((len(v) for v in keys.values()), default=1)
        self.k = min(biggest, max_targets) if max_targets > 0 else biggest

    def __len__(self) -> int:
        """Items in the view."""
        return len(self.indices)

    @property
    def groups(self) -> int:
        """How many target sets there are."""
        return len(self.keys)

    def __getitem__(self, j: int) -> dict[str, Any]:
        """The base item with `targets`, `target_mask` and `group`."""
        i = self.indices[j]
        item = dict(self.base[i])
        r = self.base.records[i]
        key = (r.obj_id, r.action_id)
        members = self.members[key][: self.k]
        poses = torch.tensor(np.array([self.base.records[m].dex_grasp for m in members]), dtype=torch.float32)
        pad = self.k - len(members)
        item["targets"] = torch.cat([poses, poses[:1].expand(pad, -1)]) if pad else poses
        item["target_mask"] = torch.tensor([True] * len(members) + [False] * pad)
        item["group"] = self.group_of[key]
        return item

    def set_epoch(self, epoch: int) -> None:
        """Fresh object points per epoch, as for IDGC."""
        if hasattr(self.base, "set_epoch"):
            self.base.set_epoch(epoch)
