"""What the baselines share with IDGC: the condition encoders, the grasp loss of the paper's Eq. (IRT), seeding.

The paper (App., "Implementation Details of SOTA Methods") re-implements every baseline "using the same encoder
structure and the loss functions defined in Equation (IRT)": here the object encoder is IDGC's PointNet++
(`encoder_preset(object_encoder)`), the text encoder IDGC's (`TextEncoder(text_backend)`), built from the same
config keys, and the grasp loss is QGC's terms (para, chamfer, object penetration, self-penetration, contact
map) with per-model weights.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dexgys.hands import load_hand
from dexgys.models._config import strict_from_dict
from dexgys.models.idgc import Condition, encode_condition
from dexgys.models.losses import chamfer_loss, contact_map_loss, object_penetration, self_penetration
from dexgys.models.pointnet2 import PointNet2Encoder, encoder_preset
from dexgys.models.text import TextEncoder

if TYPE_CHECKING:
    from dexgys.hands import HandModel


@dataclass
class EncoderFields:
    """The config keys every baseline shares with IDGCConfig (same names, same defaults as the cpu preset's)."""

    hand: str = "shadow"
    object_encoder: str = "official_object"
    text_backend: str = "minilm"
    text_dim: int | None = None
    text_max_tokens: int = 40
    rotation: str = "euler"
    t_scale: float = 0.22
    hand_points: int = 1024
    hand_points_seed: int = 0


@dataclass
class GraspLossFields:
    """Weights of the paper's Eq. (IRT) grasp loss (QGC's release weights: 10 para, 1 chamfer, 100 object
    penetration, 10 self-penetration, 10 contact map); a weight of 0 skips its term."""

    w_para: float = 10.0
    w_chamfer: float = 1.0
    w_obj_pen: float = 100.0
    w_self_pen: float = 10.0
    w_cmap: float = 10.0
    pen_reduction: str = "sum"
    cmap_reduction: str = "mean"


class ConditionEncoders(nn.Module):
    """IDGC's object PointNet++ and text encoder (+ projection), under IDGC's attribute names."""

    def __init__(self, cfg: EncoderFields, text_model_dir: str | None = None) -> None:
        super().__init__()
        self.object_encoder = PointNet2Encoder(encoder_preset(cfg.object_encoder))
        context = self.object_encoder.out_channels
        text_dim = cfg.text_dim or context
        self.text_encoder = TextEncoder(
            cfg.text_backend, out_dim=text_dim, max_tokens=cfg.text_max_tokens, model_dir=text_model_dir
        )
        self.text_proj = nn.Identity() if text_dim == context else nn.Linear(text_dim, context)
        self.width = context

    def forward(self, points: Tensor, sentences: Sequence[str]) -> Condition:
        """Object cloud [B, N, 3] and B sentences -> Condition (as IDGC.encode_condition)."""
        return encode_condition(self.object_encoder, self.text_encoder, self.text_proj, points, sentences)


def pooled(cond: Condition) -> Tensor:
    """One vector per condition [B, 2C]: max-pooled object tokens, then the mean of the non-padding text tokens."""
    obj = cond.object_tokens.max(dim=1).values
    keep = (~cond.text_mask.to(torch.bool)).to(cond.text_tokens.dtype)[..., None]
    text = (cond.text_tokens * keep).sum(1) / keep.sum(1).clamp_min(1.0)
    return torch.cat([obj, text], dim=-1)


def mlp(sizes: Sequence[int], last_act: bool = False) -> nn.Sequential:
    """Linear layers between consecutive `sizes` with ReLU between them (and after the last with `last_act`)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or last_act:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def grasp_terms(
    hand: HandModel,
    cfg: Any,
    x_pred: Tensor,
    x_target: Tensor,
    pred: Tensor,
    target: Tensor,
    points: Tensor,
    obj_pen_weight: float | None = None,
) -> tuple[dict[str, Tensor], dict[str, float]]:
    """Eq. (IRT)'s batch-averaged terms of predicted poses against targets, and their weights (0-weight terms
    are not computed). x_* are normalised poses [B, D], pred/target dex_grasp [B, 6+J], points [B, N, 3].
    `obj_pen_weight` overrides cfg.w_obj_pen (DGTR's phases)."""
    w_pen = cfg.w_obj_pen if obj_pen_weight is None else obj_pen_weight
    weights = {
        "para": cfg.w_para,
        "chamfer": cfg.w_chamfer,
        "obj_pen": w_pen,
        "self_pen": cfg.w_self_pen,
        "cmap": cfg.w_cmap,
    }
    weights = {k: float(v) for k, v in weights.items() if v}
    n, seed = cfg.hand_points, cfg.hand_points_seed
    terms: dict[str, Tensor] = {}
    pred_pts: Tensor | None = None
    target_pts: Tensor | None = None
    if "chamfer" in weights or "cmap" in weights:
        pred_pts = hand.surface_points(pred, n=n, seed=seed)
        with torch.no_grad():
            target_pts = hand.surface_points(target, n=n, seed=seed)
    if "para" in weights:
        terms["para"] = F.mse_loss(x_pred, x_target)
    if "chamfer" in weights:
        assert pred_pts is not None and target_pts is not None  # sampled above for chamfer and cmap
        terms["chamfer"] = chamfer_loss(pred_pts, target_pts).mean()
    if "obj_pen" in weights:
        terms["obj_pen"] = object_penetration(hand, pred, points, cfg.pen_reduction).mean()
    if "self_pen" in weights:
        terms["self_pen"] = self_penetration(hand, pred).mean()
    if "cmap" in weights:
        assert pred_pts is not None and target_pts is not None  # sampled above for chamfer and cmap
        terms["cmap"] = contact_map_loss(points, pred_pts, target_pts, cfg.cmap_reduction).mean()
    return terms, weights


def total(terms: dict[str, Tensor], weights: dict[str, float]) -> Tensor:
    """The weighted sum of the weighted terms (a zero tensor when there are none)."""
    out = [weights[k] * terms[k] for k in weights if k in terms]
    return torch.stack(out).sum() if out else torch.zeros(())


def pick(n: int, available: int, generator: torch.Generator | None) -> Tensor:
    """n indices into `available` items from seeded permutations (each item once before any repeats)."""
    perms = [torch.randperm(available, generator=generator) for _ in range(-(-n // available))]
    return torch.cat(perms)[:n]


class Checkpointable:
    """`config_dict` / `from_config_dict` of a model whose config dataclass is `config_cls` (mixin)."""

    config_cls: Any = None
    cfg: Any

    def config_dict(self) -> dict[str, Any]:
        """Plain-data configuration that `from_config_dict` rebuilds the model from."""
        return asdict(self.cfg)

    @classmethod
    def from_config_dict(
        cls, d: dict[str, Any], hand: HandModel | None = None, text_model_dir: str | None = None
    ) -> Any:
        """Rebuild an (untrained) model from `config_dict()`; load the state_dict afterwards."""
        cfg = strict_from_dict(cls.config_cls, d)
        if hand is None:
            hand = load_hand(cfg.hand)
        return cls(cfg, hand, text_model_dir)  # type: ignore[call-arg]  # the model class takes these, not the mixin


def no_guidance(name: str, guidance_scale: float) -> None:
    """Refuse classifier-free guidance for a model that has no unconditional branch."""
    if float(guidance_scale) != 1.0:
        raise ValueError(f"{name} has no classifier-free guidance (guidance_scale must be 1)")
