"""SceneDiffuser (Huang et al., CVPR 2023) for grasps: an eps-predicting DDPM with physics guidance in sampling.

Following the public code (scenediffuser/Scene-Diffuser @4a62ca3): T = 100, linear betas 1e-4 -> 0.01 and
"half" (antithetic) timesteps (configs/diffuser/ddpm.yaml L1-9; models/dm/ddpm.py L92-100); the network predicts
the noise and learns it by L2 (ddpm.py L113-122, configs L9); sampling is ancestral, and at every step an
"optimizer" adds a guidance gradient to the posterior mean, mean + scale * variance * grad(-E) with the gradient
clipped to +-0.1 (ddpm.py L201-207, models/optimizer/pose_in_scene.py L161-187, configs/optimizer/
grasp_with_object.yaml L3-10). The grasp optimizer of the release is a stub (grasp_with_object.py L28-64 raises
NotImplementedError); here E = object penetration + self-penetration of the pose the mean encodes, the physics
terms SceneDiffuser's paper names. The denoiser is the "UNet" of the release as DexGYSGrasp uses it (IDGC's
`PoseDecoder`), conditioned on the object and text tokens concatenated (the paper's App.). Training adds the
paper's Eq. (IRT) terms on the x0 the predicted noise implies (weight 0 drops a term: `w_obj_pen = 0` is Table 5's
"w/o L_pen").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dexgys.models.baselines.common import (
    Checkpointable,
    ConditionEncoders,
    EncoderFields,
    GraspLossFields,
    grasp_terms,
    no_guidance,
    total,
)
from dexgys.models.blocks import PoseDecoder
from dexgys.models.diffusion import GaussianDiffusion, randn
from dexgys.models.losses import object_penetration, self_penetration
from dexgys.models.pose import PoseCodec

if TYPE_CHECKING:
    from dexgys.hands import HandModel


@dataclass
class SceneDiffuserConfig(EncoderFields, GraspLossFields):
    """SceneDiffuser: the release's schedule, IDGC's decoder sizes, guidance scale 1 with +-0.1 clipping."""

    width: int = 512
    depth: int = 4
    heads: int = 8
    dim_head: int = 64
    dropout: float = 0.1
    resblock_dropout: float = 0.0
    ff_mult: float = 2.0
    time_mult: int = 2
    steps: int = 100
    beta_start: float = 1e-4
    beta_end: float = 0.01
    w_eps: float = 1.0  # the release's L2 on the noise
    guidance: float = 1.0  # the optimizer's `scale` (0: plain DDPM)
    guidance_clip: float = 0.1  # clip_grad_by_value
    guidance_pen: float = 1.0  # weight of object penetration (m, summed over object points) in E
    guidance_self_pen: float = 1.0  # weight of self-penetration (m) in E


class SceneDiffuser(Checkpointable, nn.Module):
    """Eps-predicting conditional DDPM over normalised grasps with penetration guidance while sampling."""

    def __init__(self, cfg: SceneDiffuserConfig, hand: HandModel, text_model_dir: str | None = None) -> None:
        nn.Module.__init__(self)
        if hand.name != cfg.hand:
            raise ValueError(f"config is for hand {cfg.hand!r}, got {hand.name!r}")
        self.cfg = cfg
        self.hand = hand
        self.codec = PoseCodec(hand, cfg.rotation, cfg.t_scale)
        self.diffusion = GaussianDiffusion(cfg.steps, cfg.beta_start, cfg.beta_end)
        self.cond = ConditionEncoders(cfg, text_model_dir)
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
            time=True,
            time_mult=cfg.time_mult,
        )

    @property
    def text_encoder(self) -> nn.Module:
        """The text encoder (the generator reads its token limit)."""
        return self.cond.text_encoder

    def x0_from_eps(self, x_t: Tensor, t: Tensor, eps: Tensor) -> Tensor:
        """x0 = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t)."""
        d = self.diffusion
        s = d.at_step(d.sqrt_one_minus_alphas_cumprod, t, x_t)
        return (x_t - s * eps) / d.at_step(d.sqrt_alphas_cumprod, t, x_t)

    def loss(self, batch: dict[str, Any], generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """L2 on the noise + Eq. (IRT) terms on the implied x0; `generator` seeds t and the noise."""
        cfg = self.cfg
        points, pose = batch["points"], batch["pose"]
        x0 = self.codec.encode(pose)
        t = self.diffusion.antithetic_timesteps(x0.shape[0], generator, device=x0.device)
        noise = randn(x0.shape, generator, x0)
        x_t = self.diffusion.q_sample(x0, t, noise)
        cond = self.cond(points, list(batch["guidance"]))
        eps = self.decoder(x_t, t, cond.tokens, cond.pad_mask)
        x0_hat = self.x0_from_eps(x_t, t, eps)
        terms, weights = grasp_terms(self.hand, cfg, x0_hat, x0, self.codec.decode(x0_hat), pose, points)
        terms["eps"] = F.mse_loss(eps, noise)
        weights["eps"] = cfg.w_eps
        terms["loss"] = total(terms, weights)
        return terms

    def energy(self, x: Tensor, points: Tensor) -> Tensor:
        """Guidance energy [B] of normalised poses x [B, D] on clouds [B, N, 3]: penetration + self-penetration."""
        pose = self.codec.decode(x)
        e = torch.zeros(x.shape[0], dtype=x.dtype, device=x.device)
        if self.cfg.guidance_pen:
            e = e + self.cfg.guidance_pen * object_penetration(self.hand, pose, points)
        if self.cfg.guidance_self_pen:
            e = e + self.cfg.guidance_self_pen * self_penetration(self.hand, pose)
        return e

    def guidance_step(self, mean: Tensor, variance: Tensor, points: Tensor) -> Tensor:
        """The release's optimizer step: mean + scale * variance * clip(-grad E(mean), +-clip)."""
        with torch.enable_grad():
            x = mean.detach().requires_grad_(True)
            grad = torch.autograd.grad(self.energy(x, points).sum(), x)[0]
        grad = (-grad).clamp(-self.cfg.guidance_clip, self.cfg.guidance_clip)
        return mean + self.cfg.guidance * variance * grad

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
        """n guided grasps per (cloud, sentence): dex_grasp [B, n, 6+J].

        "ddpm" is the release's sampler (all T steps); "ddim" runs `steps` (default 10) of the T with DDIM's
        update and the same guidance on its mean (variance sigma^2, or the DDPM posterior's at eta = 0).
        """
        no_guidance("SceneDiffuser", guidance_scale)
        if sampler not in ("ddpm", "ddim"):
            raise ValueError(f"sampler must be 'ddpm' or 'ddim', got {sampler!r}")
        was_training = self.training
        self.eval()
        try:
            cond = self.cond(points, sentences).repeat(n)
            cloud = points.repeat_interleave(n, dim=0)
            d = self.diffusion
            shape = (cond.object_tokens.shape[0], self.codec.dim)
            x = randn(shape, generator, cond.object_tokens)
            guided = self.cfg.guidance > 0
            seq = list(reversed(range(d.steps))) if sampler == "ddpm" else d.ddim_timesteps(steps or 10)
            for k, i in enumerate(seq):
                t = torch.full((shape[0],), i, dtype=torch.long, device=x.device)
                x0 = self.x0_from_eps(x, t, self.decoder(x, t, cond.tokens, cond.pad_mask))
                if clip_x0:
                    x0 = x0.clamp(-1.0, 1.0)
                if sampler == "ddpm":
                    mean, var, logvar = d.posterior(x0, x, t)
                    if guided:
                        mean = self.guidance_step(mean, var, cloud)
                    x = mean + (0.5 * logvar).exp() * randn(x.shape, generator, x) if i > 0 else mean
                    continue
                if k == len(seq) - 1:
                    x = self.guidance_step(x0, d.at_step(d.posterior_variance, t, x), cloud) if guided else x0
                    break
                ab = d.alphas_cumprod
                a_t, a_prev = float(ab[i]), float(ab[seq[k + 1]])
                eps = d.predict_noise(x, t, x0)
                sigma = eta * ((1.0 - a_prev) / (1.0 - a_t) * (1.0 - a_t / a_prev)) ** 0.5
                mean = a_prev**0.5 * x0 + max(1.0 - a_prev - sigma**2, 0.0) ** 0.5 * eps
                if guided:
                    var = torch.full_like(mean, sigma**2) if sigma > 0 else d.at_step(d.posterior_variance, t, x)
                    mean = self.guidance_step(mean, var, cloud)
                x = mean + sigma * randn(x.shape, generator, x) if sigma > 0 else mean
        finally:
            self.train(was_training)
        return self.codec.decode(x).reshape(points.shape[0], n, -1)


SceneDiffuser.config_cls = SceneDiffuserConfig
