"""QGC, DexGYSGrasp's quality grasp component: one regression pass that refines a coarse IDGC grasp.

Query = the normalised coarse pose; context = PointNet++ tokens of the object cloud and of the coarse hand's
surface cloud (two encoders, 16 tokens each with the "official_qgc" preset); output = a residual added to the
normalised coarse pose. Loss (release): 1 chamfer + 10 para + 100 object penetration + 10 self-penetration
+ 10 contact map, all against the matched ground-truth grasp. Beyond the release, `w_residual` > 0 adds the
mean squared residual itself: a pull towards the coarse grasp, so that QGC moves it only as far as the
penetration and contact terms need instead of towards an average of distant targets (at weight 30 it
changed nothing measurable: docs/grasping.md); `hand_features = "object_offset"` gives the hand encoder, per
hand point, the offset to the nearest object point and its length (the release encodes the two clouds apart,
so where the hand touches or enters the object is left to the decoder's cross-attention between 16 + 16
tokens).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dexgys.hands import load_hand
from dexgys.models._config import strict_from_dict
from dexgys.models.blocks import PoseDecoder
from dexgys.models.losses import chamfer_loss, contact_map_loss, nearest_index, object_penetration, self_penetration
from dexgys.models.pointnet2 import PointNet2Encoder, encoder_preset
from dexgys.models.pose import PoseCodec

if TYPE_CHECKING:
    from dexgys.hands import HandModel


@dataclass
class QGCConfig:
    """Everything that defines a QGC; defaults are the release's."""

    hand: str = "shadow"
    width: int = 512
    depth: int = 4
    heads: int = 8
    dim_head: int = 64
    dropout: float = 0.1
    resblock_dropout: float = 0.0
    ff_mult: float = 2.0
    object_encoder: str = "official_qgc"
    hand_encoder: str = "official_qgc"
    rotation: str = "euler"
    t_scale: float = 0.22
    hand_points: int = 1024
    hand_points_seed: int = 0
    hand_features: str = "none"  # "none" (release) or "object_offset" (see `hand_object_features`)
    w_chamfer: float = 1.0
    w_para: float = 10.0
    w_obj_pen: float = 100.0
    w_self_pen: float = 10.0
    w_cmap: float = 10.0
    w_residual: float = 0.0  # MSE of the normalised residual (not in the release, which has 0)
    pen_reduction: str = "sum"  # over object points, then the batch mean (release)
    cmap_reduction: str = "mean"  # over object points (release: F.mse_loss); the paper's formula sums

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> QGCConfig:
        """Build from a dict, refusing unknown keys."""
        return strict_from_dict(cls, d)


HAND_FEATURES = {"none": 0, "object_offset": 4}
OFFSET_SCALE = 0.02  # m: offsets are fed in units of 2 cm, clipped at 10 cm (farther points are simply far)


def hand_object_features(hand_pts: Tensor, points: Tensor) -> Tensor:
    """Per hand point [B, H, 3], the offset to its nearest object point [B, N, 3] and its length: [B, H, 4].

    In units of OFFSET_SCALE, clipped to +-5. The offset's direction against the point's position (objects are
    bbox-centred) tells a point inside the object from one outside, which unsigned distances alone cannot.
    """
    nearest = torch.gather(points, 1, nearest_index(hand_pts, points).unsqueeze(-1).expand(-1, -1, 3))
    offset = (nearest - hand_pts) / OFFSET_SCALE
    return torch.cat([offset, offset.norm(dim=-1, keepdim=True)], dim=-1).clamp(-5.0, 5.0)


def is_valid_step(step: Any) -> bool:
    """Whether `step` can scale QGC's residual: a finite real number >= 0."""
    return isinstance(step, (int, float)) and math.isfinite(step) and step >= 0


def qgc_preset(name: str) -> QGCConfig:
    """Named configurations: "official" and "cpu" (see `idgc_preset`)."""
    if name == "official":
        return QGCConfig()
    if name == "cpu":
        return QGCConfig(width=256, depth=4, heads=4, dim_head=64, object_encoder="light_qgc", hand_encoder="light_qgc")
    raise ValueError(f"unknown QGC preset {name!r}; known: official, cpu")


class QGC(nn.Module):
    """Refines coarse grasps [B, 6+J] on object clouds [B, N, 3] with one decoder pass (no time input).

    As for IDGC, the hand model is not a submodule: load it on the device the model runs on.
    """

    def __init__(self, cfg: QGCConfig, hand: HandModel) -> None:
        super().__init__()
        if hand.name != cfg.hand:
            raise ValueError(f"config is for hand {cfg.hand!r}, got {hand.name!r}")
        self.cfg = cfg
        self.hand = hand
        self.codec = PoseCodec(hand, cfg.rotation, cfg.t_scale)
        if cfg.hand_features not in HAND_FEATURES:
            raise ValueError(f"hand_features must be one of {', '.join(HAND_FEATURES)}, got {cfg.hand_features!r}")
        self.object_encoder = PointNet2Encoder(encoder_preset(cfg.object_encoder))
        self.hand_encoder = PointNet2Encoder(encoder_preset(cfg.hand_encoder), HAND_FEATURES[cfg.hand_features])
        context = self.object_encoder.out_channels
        hand_c = self.hand_encoder.out_channels
        self.hand_proj = nn.Identity() if hand_c == context else nn.Linear(hand_c, context)
        self.decoder = PoseDecoder(
            self.codec.dim,
            context,
            cfg.width,
            cfg.depth,
            cfg.heads,
            cfg.dim_head,
            cfg.dropout,
            cfg.resblock_dropout,
            cfg.ff_mult,
            time=False,
        )
        # Zero residual at initialisation: an untrained QGC returns the coarse grasp unchanged, so training
        # starts from the IDGC's intent-aligned pose and only learns corrections (and a QGC that is skipped
        # or barely trained can never make a grasp worse than the IDGC's).
        nn.init.zeros_(self.decoder.out_layer.weight)
        nn.init.zeros_(self.decoder.out_layer.bias)

    def encode_object(self, points: Tensor) -> Tensor:
        """Object tokens [B, M, C] of clouds [B, N, 3]: encode an object once to refine many grasps of it."""
        return self.object_encoder(points)[1]

    def refine(self, coarse: Tensor, points: Tensor, object_tokens: Tensor | None = None) -> Tensor:
        """Normalised refined pose x [B, D] = encode(coarse) + decoder residual.

        `object_tokens` [B or 1, M, C]: `encode_object(points)` when already computed (one copy broadcasts).
        """
        return self._refine(coarse, points, object_tokens)[1]

    def _refine(self, coarse: Tensor, points: Tensor, object_tokens: Tensor | None) -> tuple[Tensor, Tensor]:
        """(normalised coarse pose, normalised refined pose), both [B, D]."""
        if points.ndim != 3 or points.shape[-1] != 3 or points.shape[0] != coarse.shape[0]:
            raise ValueError(f"points must be [B, N, 3] with B = {coarse.shape[0]}, got {tuple(points.shape)}")
        coarse = coarse.detach()  # the coarse grasp is an input, not something to train through
        x = self.codec.encode(coarse)
        hand_pts = self.hand.surface_points(coarse, n=self.cfg.hand_points, seed=self.cfg.hand_points_seed).to(points)
        if object_tokens is None:
            obj = self.encode_object(points)
        else:
            if object_tokens.ndim != 3 or object_tokens.shape[0] not in (1, coarse.shape[0]):
                raise ValueError(
                    f"object_tokens must be [B or 1, M, C] with B = {coarse.shape[0]}, got {tuple(object_tokens.shape)}"
                )
            obj = object_tokens.expand(coarse.shape[0], -1, -1)
        feats = hand_object_features(hand_pts, points) if self.cfg.hand_features == "object_offset" else None
        _, hnd = self.hand_encoder(hand_pts, feats)
        context = torch.cat([obj, self.hand_proj(hnd)], dim=1)
        return x, x + self.decoder(x, None, context)

    def forward(
        self, coarse_dex_grasp: Tensor, points: Tensor, step: float = 1.0, object_tokens: Tensor | None = None
    ) -> Tensor:
        """Refined dex_grasp [B, 6+J] from coarse dex_grasp [B, 6+J] and object clouds [B, N, 3].

        `step` scales the residual in the normalised pose space: 1 is the trained QGC, 0 the coarse grasp;
        between them the grasp trades penetration for closeness to the coarse (intended) one.
        `object_tokens` as in `refine`.
        """
        x0, x = self._refine(coarse_dex_grasp, points, object_tokens)
        if step != 1.0:
            x = x0 + step * (x - x0)
        return self.codec.decode(x)

    def loss(self, batch: dict[str, Any]) -> dict[str, Tensor]:
        """Weighted loss of a batch (`coarse` [B, 6+J], `pose` matched ground truth [B, 6+J], `points` [B, N, 3]).

        Returns `loss` and the batch-averaged terms `para` (MSE, normalised), `chamfer` (m^2, summed),
        `obj_pen` (m, `pen_reduction` over object points), `self_pen` (m, ordered pairs), `cmap` (unitless),
        and `residual` (MSE, normalised) only when `w_residual` is not 0 (so that release runs log what they did).
        """
        cfg = self.cfg
        points, target = batch["points"], batch["pose"]
        x = self.refine(batch["coarse"], points)
        pred = self.codec.decode(x)
        n, seed = cfg.hand_points, cfg.hand_points_seed
        pred_pts = self.hand.surface_points(pred, n=n, seed=seed)
        with torch.no_grad():
            target_pts = self.hand.surface_points(target, n=n, seed=seed)
        terms = {
            "para": F.mse_loss(x, self.codec.encode(target)),
            "chamfer": chamfer_loss(pred_pts, target_pts).mean(),
            "obj_pen": object_penetration(self.hand, pred, points, cfg.pen_reduction).mean(),
            "self_pen": self_penetration(self.hand, pred).mean(),
            "cmap": contact_map_loss(points, pred_pts, target_pts, cfg.cmap_reduction).mean(),
        }
        weights = {
            "para": cfg.w_para,
            "chamfer": cfg.w_chamfer,
            "obj_pen": cfg.w_obj_pen,
            "self_pen": cfg.w_self_pen,
            "cmap": cfg.w_cmap,
        }
        if cfg.w_residual:
            terms["residual"] = F.mse_loss(x, self.codec.encode(batch["coarse"].detach()))
            weights["residual"] = cfg.w_residual
        # sum() starts from the int 0; weights is never empty, so the result is a tensor.
        terms["loss"] = cast(Tensor, sum(weights[k] * terms[k] for k in weights))
        return terms

    def config_dict(self) -> dict[str, Any]:
        """Plain-data configuration that `from_config_dict` rebuilds the model from."""
        return asdict(self.cfg)

    @classmethod
    def from_config_dict(cls, d: dict[str, Any], hand: HandModel | None = None) -> QGC:
        """Rebuild an (untrained, identity) QGC from `config_dict()`; load the state_dict afterwards."""
        cfg = QGCConfig.from_dict(d)
        if hand is None:
            hand = load_hand(cfg.hand)
        return cls(cfg, hand)
