"""GraspTTA (Jiang et al., ICCV 2021): GraspCVAE + a ContactNet + test-time adaptation by contact consistency.

Following the public code (hwjiang1510/GraspTTA @ef7fcfa):
- ContactNet (network/cmapnet_objhand.py L9-53): PointNet features of the object and of the hand, fused, and a
  per-object-point MLP with a sigmoid that regresses the object's contact map. Here: per-point object features
  (MLP on xyz) with the object's and the hand's max-pooled PointNet features broadcast to every point, an MLP
  256-128-1 and a sigmoid; trained (MSE) to the target grasp's contact map with the generator's reconstruction as
  its input hand the target perturbed in the normalised pose space (the paper feeds the generator's
  reconstructions; the training code is not public).
- Test-time adaptation (gen_diverse_grasp_ho3d.py L69-94, utils/loss.py L15-70): the generated hand's parameters
  are optimised (there SGD, 300 steps) on contact + consistency + 7 x penetration, where consistency is the MSE
  between the contact map the hand makes (utils.get_pseudo_cmap) and ContactNet's map normalised by its maximum
  and detached (L86-87), contact pulls the object points within 2 cm of the hand onto it (loss.py L15-44, L69),
  and penetration sums the depth of object points inside the hand (L58-63). Here the pose is optimised in the
  normalised space by Adam (`tta_steps`, `tta_lr`), penetration is `object_penetration` (the hand's exact
  collision geometry), contact uses the whole hand surface cloud (the release's MANO fingertip vertex lists do not
  exist for the Shadow Hand), and the contact maps are `metrics.contact_map`'s.
`TestTimeAdapted` wraps any generator kind: GraspTTA = GraspCVAE + it; Table 2's "IDGC + TTA" = IDGC + it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dexgys.models.baselines.common import Checkpointable, mlp
from dexgys.models.baselines.graspcvae import GraspCVAE, GraspCVAEConfig
from dexgys.models.diffusion import randn
from dexgys.models.idgc import IDGC, IDGCConfig
from dexgys.models.losses import _contact_map, nearest_sq_distance, object_penetration

if TYPE_CHECKING:
    from dexgys.hands import HandModel


@dataclass
class TTAFields:
    """ContactNet's size and loss weight, and the test-time adaptation's schedule and objective weights."""

    contact_points: int = 512  # hand surface points ContactNet sees
    contact_width: int = 128
    w_contactnet: float = 1.0  # ContactNet's MSE in the joint training loss
    w_base: float = 1.0  # the base's loss; 0 trains the ContactNet alone on a base loaded by `init`
    contact_noise: float = 0.1  # std of the normalised-pose noise on ContactNet's training input hands
    tta_steps: int = 100
    tta_lr: float = 0.01  # Adam on the normalised pose
    tta_consistency: float = 1.0  # w of sum over object points of (c_hand - c_net / max c_net)^2
    tta_contact: float = 100.0  # w of the mean squared distance (m^2) of near object points to the hand
    tta_pen: float = 7.0  # w of object penetration (m, summed over object points)
    tta_near: float = 0.02  # m: object points this close to the hand are pulled onto it (release: 2 cm)


class ContactNet(nn.Module):
    """Object cloud [B, N, 3] + hand cloud [B, H, 3] -> the object's predicted contact map [B, N] in (0, 1).

    The head's first layer acts on [point feature, object feature, hand feature]; it is split into an object part
    and a hand part (the same linear map) so that the test-time adaptation, whose object does not change,
    computes the object part once (`object_part`).
    """

    def __init__(self, width: int = 128) -> None:
        super().__init__()
        self.obj_point = mlp([3, width // 2, width], last_act=True)
        self.obj_global = mlp([width, 2 * width], last_act=True)
        self.hand_point = mlp([3, width // 2, width, 2 * width], last_act=True)
        self.head_object = nn.Linear(3 * width, 2 * width)
        self.head_hand = nn.Linear(2 * width, 2 * width, bias=False)
        self.head = mlp([2 * width, width, 1])

    def object_part(self, points: Tensor) -> Tensor:
        """The head's first-layer term of the object [B, N, 2 width] (without the hand's)."""
        f = self.obj_point(points)
        g = self.obj_global(f).max(dim=1).values[:, None].expand(-1, points.shape[1], -1)
        return self.head_object(torch.cat([f, g], dim=-1))

    def forward(self, points: Tensor, hand_points: Tensor, object_part: Tensor | None = None) -> Tensor:
        """Contact map [B, N] (sigmoid) of the object points; `object_part` = `object_part(points)` if known."""
        obj = self.object_part(points) if object_part is None else object_part
        hand = self.head_hand(self.hand_point(hand_points).max(dim=1).values)[:, None]
        return torch.sigmoid(self.head(torch.relu(obj + hand))).squeeze(-1)


class TestTimeAdapted(Checkpointable, nn.Module):
    """A generator (`base`) + ContactNet, trained together; sampling adapts the base's grasps at test time."""

    base_cls: Any = None
    base_config_cls: Any = None

    def __init__(self, cfg: Any, hand: HandModel, text_model_dir: str | None = None) -> None:
        nn.Module.__init__(self)
        self.cfg = cfg
        self.hand = hand
        names = {f.name for f in fields(self.base_config_cls)}
        base_cfg = self.base_config_cls(**{k: getattr(cfg, k) for k in names})
        self.base = self.base_cls(base_cfg, hand, text_model_dir)
        self.codec = self.base.codec
        self.contact_net = ContactNet(cfg.contact_width)

    @property
    def text_encoder(self) -> nn.Module:
        """The base's text encoder."""
        return self.base.text_encoder

    @property
    def diffusion(self) -> Any:
        """The base's diffusion schedule (None for a VAE): the generator checks sampler steps against it."""
        return getattr(self.base, "diffusion", None)

    def hand_cloud(self, pose: Tensor) -> Tensor:
        """ContactNet's hand surface points [B, contact_points, 3] (fixed seed)."""
        return self.hand.surface_points(pose, n=self.cfg.contact_points, seed=0)

    @property
    def has_unused_parameters(self) -> bool:
        """Whether training leaves parameters without gradients (the base, at w_base = 0): DDP must know."""
        return not self.cfg.w_base

    @property
    def needs_init(self) -> bool:
        """Whether the network is only useful started from trained base weights (w_base = 0)."""
        return not self.cfg.w_base

    def loss(self, batch: dict[str, Any], generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """w_base x the base's loss + w_contactnet x ContactNet's MSE to the target's contact map (disjoint
        parameters; at w_base = 0 the base is not run at all)."""
        if self.cfg.w_base:
            terms = dict(self.base.loss(batch, generator))
            terms["loss"] = self.cfg.w_base * terms["loss"]
        else:
            terms = {"loss": torch.zeros((), device=batch["points"].device)}
        points, pose = batch["points"], batch["pose"]
        with torch.no_grad():
            # ContactNet's input hand: the target grasp perturbed in the normalised space (a stand-in for the
            # generator's reconstructions, which a diffusion base would need a whole sampling run for).
            x0 = self.codec.encode(pose)
            made = self.codec.decode(x0 + self.cfg.contact_noise * randn(x0.shape, generator, x0))
            target = _contact_map(points, self.hand.surface_points(pose, n=self.cfg.hand_points, seed=0), 60.0)
        pred = self.contact_net(points, self.hand_cloud(made))
        terms["contactnet"] = F.mse_loss(pred, target)
        terms["loss"] = terms["loss"] + self.cfg.w_contactnet * terms["contactnet"]
        return terms

    def objective(self, x: Tensor, points: Tensor, object_part: Tensor | None = None) -> dict[str, Tensor]:
        """The adaptation's terms [B] for normalised poses x [B, D] on clouds [B, N, 3], and their sum `loss`.

        `object_part`: ContactNet's `object_part(points)` when already computed (the adaptation's loop).
        """
        cfg = self.cfg
        pose = self.codec.decode(x)
        h = self.hand_cloud(pose)
        d2 = nearest_sq_distance(points, h)
        # metrics.contact_map's formula on the same nearest distances (the clamp keeps sqrt's gradient finite)
        mine = 1.0 - 2.0 * (torch.sigmoid(60.0 * d2.clamp_min(1e-12).sqrt()) - 0.5)
        with torch.no_grad():
            net = self.contact_net(points, h.detach(), object_part)
            net = net / net.max(dim=1, keepdim=True).values.clamp_min(1e-6)
        near = (d2 < cfg.tta_near**2).to(d2.dtype)
        out = {
            "consistency": ((mine - net) ** 2).sum(-1),
            "contact": (d2 * near).sum(-1) / near.sum(-1).clamp_min(1.0),
            "pen": object_penetration(self.hand, pose, points),
        }
        out["loss"] = (
            cfg.tta_consistency * out["consistency"] + cfg.tta_contact * out["contact"] + cfg.tta_pen * out["pen"]
        )
        return out

    def adapt(self, pose: Tensor, points: Tensor, steps: int | None = None) -> Tensor:
        """Test-time adaptation of grasps [B, 6+J] on clouds [B, N, 3]: `steps` Adam steps (deterministic)."""
        steps = self.cfg.tta_steps if steps is None else steps
        if steps <= 0:
            return pose
        with torch.no_grad():
            object_part = self.contact_net.object_part(points)  # the object does not move: computed once
        with torch.enable_grad():
            x = self.codec.encode(pose.detach()).clone().requires_grad_(True)
            opt = torch.optim.Adam([x], lr=self.cfg.tta_lr)
            for _ in range(steps):
                opt.zero_grad()
                self.objective(x, points, object_part)["loss"].sum().backward()
                opt.step()
        return self.codec.decode(x.detach())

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
        adapt: bool = True,
    ) -> Tensor:
        """The base's n grasps per (cloud, sentence), then adapted: dex_grasp [B, n, 6+J]."""
        was_training = self.training
        self.eval()
        try:
            out = self.base.sample(
                points,
                sentences,
                n=n,
                sampler=sampler,
                steps=steps,
                eta=eta,
                generator=generator,
                clip_x0=clip_x0,
                guidance_scale=guidance_scale,
            )
            if adapt:
                flat = out.reshape(points.shape[0] * n, -1)
                flat = self.adapt(flat, points.repeat_interleave(n, dim=0))
                out = flat.reshape(points.shape[0], n, -1)
        finally:
            self.train(was_training)
        return out


@dataclass
class GraspTTAConfig(GraspCVAEConfig, TTAFields):
    """GraspTTA: GraspCVAE's keys and the TTA keys."""


@dataclass
class IDGCTTAConfig(IDGCConfig, TTAFields):
    """Table 2's IDGC + TTA: IDGC's keys and the TTA keys."""


class GraspTTA(TestTimeAdapted):
    """GraspCVAE + ContactNet + test-time adaptation."""

    base_cls, base_config_cls, config_cls = GraspCVAE, GraspCVAEConfig, GraspTTAConfig


class IDGCTTA(TestTimeAdapted):
    """IDGC + ContactNet + test-time adaptation (Table 2)."""

    base_cls, base_config_cls, config_cls = IDGC, IDGCConfig, IDGCTTAConfig
