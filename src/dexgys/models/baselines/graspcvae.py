"""GraspCVAE (Jiang et al., ICCV 2021; GraspTTA's generator): a conditional VAE over the normalised grasp.

Following the public code (hwjiang1510/GraspTTA @ef7fcfa, network/CVAE.py and
network/affordanceNet_obman_mano_vertex.py): an encoder MLP over [hand feature, condition] gives the mean and
log-variance of a 64-d latent (CVAE.py L47-73, layer sizes [1024, 512, 256] in affordanceNet L14); the decoder MLP
maps [z, condition] to the hand parameters (CVAE.py L76-98, sizes [1024, 256, 61]); sampling draws z ~ N(0, I)
(CVAE.py L39-44). The condition is the paper's (App.): the object feature and the language feature concatenated
(here IDGC's PointNet++ tokens max-pooled and IDGC's text tokens averaged). Loss: KL + the paper's Eq. (IRT)
terms on the reconstruction (para, chamfer, object penetration, self-penetration, contact map).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor, nn

from dexgys.models._config import strict_from_dict
from dexgys.models.baselines.common import (
    Checkpointable,
    ConditionEncoders,
    EncoderFields,
    GraspLossFields,
    grasp_terms,
    mlp,
    no_guidance,
    pooled,
    total,
)
from dexgys.models.diffusion import randn
from dexgys.models.pose import PoseCodec

if TYPE_CHECKING:
    from dexgys.hands import HandModel


@dataclass
class GraspCVAEConfig(EncoderFields, GraspLossFields):
    """GraspCVAE: the release's layer sizes (encoder 512-256, latent 64, decoder 1024-256) and the paper's loss."""

    latent: int = 64
    encoder_sizes: list[int] = field(default_factory=lambda: [512, 256])
    decoder_sizes: list[int] = field(default_factory=lambda: [1024, 256])
    w_kl: float = 0.1  # the KL weight (GraspTTA's training code is not public: our choice, see docs/baselines.md)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GraspCVAEConfig:
        """Build from a dict, refusing unknown keys."""
        return strict_from_dict(cls, d)


class GraspCVAE(Checkpointable, nn.Module):
    """Conditional VAE: q(z | grasp, object, sentence) in training, p(grasp | z, object, sentence) to sample."""

    def __init__(self, cfg: GraspCVAEConfig, hand: HandModel, text_model_dir: str | None = None) -> None:
        nn.Module.__init__(self)
        if hand.name != cfg.hand:
            raise ValueError(f"config is for hand {cfg.hand!r}, got {hand.name!r}")
        if cfg.latent < 1 or not cfg.encoder_sizes or not cfg.decoder_sizes:
            raise ValueError("latent must be >= 1 and the encoder and decoder need at least one layer each")
        self.cfg = cfg
        self.hand = hand
        self.codec = PoseCodec(hand, cfg.rotation, cfg.t_scale)
        self.cond = ConditionEncoders(cfg, text_model_dir)
        c = 2 * self.cond.width
        d = self.codec.dim
        self.encoder = mlp([d + c, *cfg.encoder_sizes], last_act=True)
        self.to_mean = nn.Linear(cfg.encoder_sizes[-1], cfg.latent)
        self.to_log_var = nn.Linear(cfg.encoder_sizes[-1], cfg.latent)
        self.decoder = mlp([cfg.latent + c, *cfg.decoder_sizes, d])

    @property
    def text_encoder(self) -> nn.Module:
        """The text encoder (the generator reads its token limit)."""
        return self.cond.text_encoder

    def condition(self, points: Tensor, sentences: Sequence[str]) -> Tensor:
        """The condition vector [B, 2C] of clouds [B, N, 3] and sentences."""
        return pooled(self.cond(points, sentences))

    def decode(self, z: Tensor, c: Tensor) -> Tensor:
        """Normalised poses [B, D] from latents [B, latent] and conditions [B, 2C]."""
        return self.decoder(torch.cat([z, c], dim=-1))

    def loss(self, batch: dict[str, Any], generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """KL + Eq. (IRT) terms of the reconstruction; `generator` seeds the reparameterisation noise."""
        cfg = self.cfg
        points, pose = batch["points"], batch["pose"]
        x0 = self.codec.encode(pose)
        c = self.condition(points, list(batch["guidance"]))
        h = self.encoder(torch.cat([x0, c], dim=-1))
        mean, log_var = self.to_mean(h), self.to_log_var(h)
        z = mean + (0.5 * log_var).exp() * randn(mean.shape, generator, mean)
        x = self.decode(z, c)
        terms, weights = grasp_terms(self.hand, cfg, x, x0, self.codec.decode(x), pose, points)
        terms["kl"] = (-0.5 * (1 + log_var - mean.square() - log_var.exp()).sum(-1)).mean()
        weights["kl"] = cfg.w_kl
        terms["loss"] = total(terms, weights)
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
        """n grasps per (cloud, sentence): dex_grasp [B, n, 6+J], z ~ N(0, I) from `generator`.

        The diffusion arguments (sampler, steps, eta, clip_x0) do not apply and are ignored; guidance_scale
        must be 1 (no unconditional model).
        """
        no_guidance("GraspCVAE", guidance_scale)
        was_training = self.training
        self.eval()
        try:
            c = self.condition(points, sentences).repeat_interleave(n, dim=0)
            z = randn((c.shape[0], self.cfg.latent), generator, c)
            x = self.decode(z, c)
        finally:
            self.train(was_training)
        return self.codec.decode(x).reshape(points.shape[0], n, -1)


GraspCVAE.config_cls = GraspCVAEConfig
