"""Energies shared by human grasp synthesis and HOIR: contacts, penetration, contact maps, force closure."""

from __future__ import annotations

import torch
from torch import Tensor

CMAP_SHARPNESS = 60.0


def soft_min(x: Tensor, tau: float, dim: int = -1) -> Tensor:
    """Smooth minimum -tau log sum exp(-x / tau) along dim (equals min as tau -> 0)."""
    return -tau * torch.logsumexp(-x / tau, dim=dim)


def contact_map_from_distance(d: Tensor, sharpness: float = CMAP_SHARPNESS) -> Tensor:
    """DexGYS contact value 1 - 2 (sigmoid(60 d) - 0.5) of distances d (m) to the hand."""
    return 1.0 - 2.0 * (torch.sigmoid(sharpness * d) - 0.5)


def normal_opposition(normals: Tensor, weights: Tensor | None = None) -> Tensor:
    """Force-closure proxy [B]: squared norm of the mean of contact normals [B, K, 3] (0 when they cancel)."""
    if weights is None:
        m = normals.mean(1)
    else:
        m = (normals * weights[..., None]).sum(1) / weights.sum(1, keepdim=True).clamp_min(1e-9)
    return (m * m).sum(-1)


def joint_limit_energy(q: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Sum over joints of the amount out of limits [B] (DexGYS L_joint)."""
    return (torch.relu(q - hi) + torch.relu(lo - q)).sum(-1)
