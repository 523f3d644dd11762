"""IDGC, DexGYSGrasp's intention and diversity grasp component: a conditional diffusion model of grasps.

Condition = PointNet++ tokens of the object cloud + text-encoder tokens of the guidance; the decoder predicts
the normalised pose x0 from x_t (the release's `pred_x0`). Loss (release): 10 MSE(x0_hat, x0) + 1 hand chamfer
+ 10 self-penetration, and no object penetration (weight 0 by default, the paper's point).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dexgys.hands import load_hand
from dexgys.models._config import strict_from_dict
from dexgys.models.blocks import PoseDecoder
from dexgys.models.decoder_step import DecoderStep
from dexgys.models.diffusion import GaussianDiffusion, randn
from dexgys.models.losses import chamfer_loss, object_penetration, self_penetration
from dexgys.models.pointnet2 import PointNet2Encoder, encoder_preset
from dexgys.models.pose import PoseCodec
from dexgys.models.text import TextEncoder

if TYPE_CHECKING:
    from dexgys.hands import HandModel

DDIM_STEPS = 10  # DDIM's steps when a caller gives none
NULL_TEXT = ""  # the sentence of the unconditional model (classifier-free guidance)


def encode_condition(
    object_encoder: nn.Module, text_encoder: nn.Module, text_proj: nn.Module, points: Tensor, sentences: Sequence[str]
) -> Condition:
    """Object cloud [B, N, 3] and B sentences -> Condition, through the given encoders (IDGC's and the baselines')."""
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"points must be [B, N, 3], got {tuple(points.shape)}")
    if len(sentences) != points.shape[0]:
        raise ValueError(f"{len(sentences)} sentences for {points.shape[0]} point clouds")
    _, obj = object_encoder(points)
    tokens, mask = text_encoder(list(sentences))
    tokens = text_proj(tokens.to(device=obj.device, dtype=obj.dtype))
    return Condition(obj, tokens, mask.to(obj.device))


@dataclass
class IDGCConfig:
    """Everything that defines an IDGC; defaults are the release's (width 512, 4 blocks, 8 x 64 heads)."""

    hand: str = "shadow"
    width: int = 512
    depth: int = 4
    heads: int = 8
    dim_head: int = 64
    dropout: float = 0.1  # transformer dropout (release 0.1)
    resblock_dropout: float = 0.0  # residual-MLP dropout (release 0.0)
    ff_mult: float = 2.0
    time_mult: int = 2
    object_encoder: str = "official_object"
    text_backend: str = "minilm"
    text_dim: int | None = None  # None: the object encoder's width, so the two token sets concatenate as is
    text_max_tokens: int = 40
    rotation: str = "euler"
    t_scale: float = 0.22
    steps: int = 100
    beta_start: float = 1e-4
    beta_end: float = 0.01
    clip_x0: bool = False
    w_para: float = 10.0
    w_chamfer: float = 1.0
    w_self_pen: float = 10.0
    w_obj_pen: float = 0.0
    hand_points: int = 1024
    hand_points_seed: int = 0
    # Classifier-free guidance (not in the release): in training, each sentence is replaced by the empty one
    # with this probability, so that the same network also learns the unconditional x0 that sampling's
    # `guidance_scale` extrapolates away from. 0 trains exactly as before.
    cond_dropout: float = 0.0

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> IDGCConfig:
        """Build from a dict, refusing unknown keys."""
        return strict_from_dict(cls, d)


def idgc_preset(name: str) -> IDGCConfig:
    """Named configurations: "official" (the release's sizes) and "cpu" (small enough to ship and train on CPU)."""
    if name == "official":
        return IDGCConfig()
    if name == "cpu":
        return IDGCConfig(width=256, depth=4, heads=4, dim_head=64, object_encoder="light_object", text_dim=256)
    raise ValueError(f"unknown IDGC preset {name!r}; known: official, cpu")


@dataclass
class Condition:
    """Encoded condition: object tokens [B, M, C], text tokens [B, L, C], text padding mask [B, L] (True = pad)."""

    object_tokens: Tensor
    text_tokens: Tensor
    text_mask: Tensor

    @property
    def tokens(self) -> Tensor:
        """Object then text tokens [B, M + L, C], the cross-attention keys."""
        return torch.cat([self.object_tokens, self.text_tokens], dim=1)

    @property
    def pad_mask(self) -> Tensor:
        """[B, M + L] bool, True where a key is padding (object tokens never are)."""
        obj = torch.zeros(self.object_tokens.shape[:2], dtype=torch.bool, device=self.text_mask.device)
        return torch.cat([obj, self.text_mask.to(torch.bool)], dim=1)

    def repeat(self, n: int) -> Condition:
        """Each condition repeated n times in a row ([B] -> [B * n], b-major)."""
        parts = (self.object_tokens, self.text_tokens, self.text_mask)
        return Condition(*(x.repeat_interleave(n, dim=0) for x in parts))


class IDGC(nn.Module):
    """Conditional diffusion over normalised grasps, conditioned on an object cloud and a sentence.

    The hand model is not a submodule: `.to(device)` moves the networks only, so load the hand on the device the
    model runs on (`load_hand(name, device=...)`).
    """

    def __init__(self, cfg: IDGCConfig, hand: HandModel, text_model_dir: str | None = None) -> None:
        super().__init__()
        if hand.name != cfg.hand:
            raise ValueError(f"config is for hand {cfg.hand!r}, got {hand.name!r}")
        self.cfg = cfg
        self.hand = hand  # not a module: the hand model lives on its own device (load_hand(device=...))
        self.codec = PoseCodec(hand, cfg.rotation, cfg.t_scale)
        self.diffusion = GaussianDiffusion(cfg.steps, cfg.beta_start, cfg.beta_end)
        self.object_encoder = PointNet2Encoder(encoder_preset(cfg.object_encoder))
        context = self.object_encoder.out_channels
        text_dim = cfg.text_dim or context
        self.text_encoder = TextEncoder(
            cfg.text_backend, out_dim=text_dim, max_tokens=cfg.text_max_tokens, model_dir=text_model_dir
        )
        # Only when the widths differ: the release feeds both 512-wide token sets to attention unprojected.
        self.text_proj = nn.Identity() if text_dim == context else nn.Linear(text_dim, context)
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
            time=True,
            time_mult=cfg.time_mult,
        )

    # ----- conditioning and denoising ------------------------------------------------------------------------
    def encode_condition(self, points: Tensor, sentences: Sequence[str]) -> Condition:
        """Object cloud [B, N, 3] (bbox-centred, used as given) and B sentences -> Condition."""
        return encode_condition(self.object_encoder, self.text_encoder, self.text_proj, points, sentences)

    def denoise(self, x_t: Tensor, t: Tensor, cond: Condition) -> Tensor:
        """Predicted x0 [B, D] from x_t [B, D] at timesteps t [B]."""
        return self.decoder(x_t, t, cond.tokens, cond.pad_mask)

    # ----- training -----------------------------------------------------------------------------------------
    def loss(self, batch: dict[str, Any], generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """Weighted loss of a collated batch (`points` [B, N, 3], `guidance` list[str], `pose` [B, 6+J]).

        Returns `loss` (the total) and each term, batch-averaged: `para` (MSE of normalised poses),
        `chamfer` (m^2, summed over the 2 x hand_points points), `self_pen` (m, ordered pairs), and
        `obj_pen` (m, summed over object points) when its weight is not 0. `generator` seeds t and noise.
        """
        cfg = self.cfg
        points, pose = batch["points"], batch["pose"]
        x0 = self.codec.encode(pose)
        t = self.diffusion.antithetic_timesteps(x0.shape[0], generator, device=x0.device)
        x_t = self.diffusion.q_sample(x0, t, randn(x0.shape, generator, x0))
        sentences = list(batch["guidance"])
        if cfg.cond_dropout > 0:
            drop = torch.rand(len(sentences), generator=generator) < cfg.cond_dropout
            sentences = [NULL_TEXT if d else s for s, d in zip(sentences, drop.tolist())]
        x0_hat = self.denoise(x_t, t, self.encode_condition(points, sentences))
        pred = self.codec.decode(x0_hat)
        n, seed = cfg.hand_points, cfg.hand_points_seed
        with torch.no_grad():
            target_pts = self.hand.surface_points(pose, n=n, seed=seed)
        terms = {
            "para": F.mse_loss(x0_hat, x0),
            "chamfer": chamfer_loss(self.hand.surface_points(pred, n=n, seed=seed), target_pts).mean(),
            "self_pen": self_penetration(self.hand, pred).mean(),
        }
        weights = {"para": cfg.w_para, "chamfer": cfg.w_chamfer, "self_pen": cfg.w_self_pen}
        if cfg.w_obj_pen:
            terms["obj_pen"] = object_penetration(self.hand, pred, points).mean()
            weights["obj_pen"] = cfg.w_obj_pen
        # sum() starts from the int 0; weights is never empty, so the result is a tensor.
        terms["loss"] = cast(Tensor, sum(weights[k] * terms[k] for k in weights))
        return terms

    # ----- sampling -----------------------------------------------------------------------------------------
    @torch.no_grad()
    def sample(
        self,
        points: Tensor,
        sentences: Sequence[str],
        n: int = 1,
        sampler: str = "ddpm",
        steps: int | None = None,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        clip_x0: bool | None = None,
        guidance_scale: float = 1.0,
    ) -> Tensor:
        """n grasps per (cloud, sentence): dex_grasp [B, n, 6+J]; conditions are encoded once and repeated.

        `sampler` "ddpm" (all T steps, the release; `steps` and `eta` are ignored) or "ddim" (`steps`, default 10,
        deterministic given the generator at eta 0). `clip_x0` None uses the config's.
        `guidance_scale` s != 1: classifier-free guidance, x0 = x0(null) + s (x0(sentence) - x0(null)), with the
        empty sentence as the null condition (meaningful for a model trained with `cond_dropout` > 0); s = 1 is
        the plain conditional sampler, bit for bit.
        Runs in eval mode (no dropout) and restores the previous mode.
        """
        if sampler not in ("ddpm", "ddim"):
            raise ValueError(f"sampler must be 'ddpm' or 'ddim', got {sampler!r}")
        clip = self.cfg.clip_x0 if clip_x0 is None else clip_x0
        was_training = self.training
        self.eval()
        try:
            guided = float(guidance_scale) != 1.0
            b = points.shape[0]
            if guided:  # the sentences and the null sentence in one batch: one padding, one pass per step
                once = self.encode_condition(torch.cat([points, points]), list(sentences) + [NULL_TEXT] * b)
            else:
                once = self.encode_condition(points, sentences)
            cond = once.repeat(n)
            # The condition is the same at every step: its cross-attention keys and values are projected once,
            # on one copy per condition, and repeated (b-major, like Condition.repeat).
            kv = [
                (k.repeat_interleave(n, dim=0), v.repeat_interleave(n, dim=0))
                for k, v in self.decoder.context_kv(once.tokens)
            ]
            pad = cond.pad_mask
            ref = cond.object_tokens[: b * n]
            shape = (ref.shape[0], self.codec.dim)
            # The time MLPs' outputs depend on t alone: one pass over all T timesteps replaces one per step.
            steps_all = torch.arange(self.diffusion.steps, device=ref.device)
            table = self.decoder.time_terms(steps_all, ref.dtype)

            # The pose is one token: the decoder's 2-D pass gives the same bits in about 2/3 of the time on a CPU.
            step = DecoderStep(self.decoder)

            def fn(x_t: Tensor, t: Tensor) -> Tensor:
                if not guided:
                    return step(x_t, kv, pad, [term[t] for term in table])
                tt = torch.cat([t, t])
                both = step(torch.cat([x_t, x_t]), kv, pad, [term[tt] for term in table])
                with_text, null = both.chunk(2)
                return null + float(guidance_scale) * (with_text - null)

            x_T = randn(shape, generator, ref)
            # The loop's tensors never leave it (x is copied out), so it can skip autograd's bookkeeping; the
            # condition is encoded outside it, since the text encoder caches features that training reuses.
            with torch.inference_mode():
                if sampler == "ddpm":
                    x = self.diffusion.ddpm_sample(fn, shape, generator, clip_x0=clip, x_T=x_T)
                else:
                    x = self.diffusion.ddim_sample(
                        fn, shape, steps or DDIM_STEPS, eta, generator, clip_x0=clip, x_T=x_T
                    )
            x = x.clone()
        finally:
            self.train(was_training)
        return self.codec.decode(x).reshape(points.shape[0], n, -1)

    # ----- checkpoints --------------------------------------------------------------------------------------
    def config_dict(self) -> dict[str, Any]:
        """Plain-data configuration that `from_config_dict` rebuilds the model from."""
        return asdict(self.cfg)

    @classmethod
    def from_config_dict(
        cls, d: dict[str, Any], hand: HandModel | None = None, text_model_dir: str | None = None
    ) -> IDGC:
        """Rebuild an (untrained) IDGC from `config_dict()`; load the state_dict afterwards."""
        cfg = IDGCConfig.from_dict(d)
        if hand is None:
            hand = load_hand(cfg.hand)
        return cls(cfg, hand, text_model_dir)
