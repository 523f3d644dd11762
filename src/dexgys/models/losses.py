"""Training losses of DexGYSGrasp, per grasp ([B]); callers average over the batch.

The chamfer and contact-map losses have the values of `dexgys.metrics.grasp.hand_chamfer` / `contact_map`
(tests hold them to that), but find nearest neighbours without gradient and differentiate only through the
chosen pairs: the same (sub)gradient as min over `cdist`, without the [B, N, M] backward, which made a
batch-16 QGC step on 4096 object points several times slower on CPU.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

if TYPE_CHECKING:
    from dexgys.hands import HandModel


def _reduce(x: Tensor, reduction: str) -> Tensor:
    if reduction == "sum":
        return x.sum(-1)
    if reduction == "mean":
        return x.mean(-1)
    raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")


# Pairs per no-grad distance block: 2**22 floats (16 MiB) bounds memory whatever B * N * M is.
_NN_CHUNK = 1 << 22


def nearest_index(a: Tensor, b: Tensor) -> Tensor:
    """For each point of a [B, N, 3], the index of its nearest point of b [B, M, 3]: [B, N] long (no gradient)."""
    if a.ndim != 3 or b.ndim != 3 or a.shape[0] != b.shape[0] or a.shape[-1] != b.shape[-1]:
        raise ValueError(f"need [B, N, 3] and [B, M, 3], got {tuple(a.shape)} and {tuple(b.shape)}")
    bsz, n, m = a.shape[0], a.shape[1], max(1, b.shape[1])
    idx = torch.empty(bsz, n, dtype=torch.long, device=a.device)
    with torch.no_grad():
        ad, bd = a.detach(), b.detach()
        if n * m <= _NN_CHUNK:  # whole clouds, several at a time
            step = _NN_CHUNK // (n * m)
            for s in range(0, bsz, step):
                idx[s : s + step] = torch.cdist(ad[s : s + step], bd[s : s + step]).min(-1).indices
        else:  # blocks of rows of one cloud
            rows = max(1, _NN_CHUNK // m)
            for i in range(bsz):
                for s in range(0, n, rows):
                    idx[i, s : s + rows] = torch.cdist(ad[i, s : s + rows], bd[i]).min(-1).indices
    return idx


def nearest_sq_distance(a: Tensor, b: Tensor) -> Tensor:
    """For each point of a [B, N, 3], the squared distance (m^2) to its nearest point of b [B, M, 3]: [B, N].

    Differentiable in a and b through the nearest pairs only; ties go to the lowest index of b.
    """
    idx = nearest_index(a, b)
    nearest = torch.gather(b, 1, idx[..., None].expand(-1, -1, b.shape[-1]))
    return (a - nearest).square().sum(-1)


def object_penetration(hand: HandModel, pose: Tensor, object_points: Tensor, reduction: str = "sum") -> Tensor:
    """Penetration [B] (m): over object points [B, P, 3], the depth max(0, -d) inside the hand's collision geometry.

    d is `hand.signed_distance` (exact for the boxes and capsules, differentiable). "sum" is the paper's
    L_pen = sum_i I(d_i inside) depth_i; "mean" divides by P. The release instead sums a *squared* distance
    for capsules (to a point on the capsule's far side), so its weight 100 is not directly comparable.
    """
    d = hand.signed_distance(object_points, pose)
    return _reduce((-d).clamp_min(0.0), reduction)


def self_penetration(hand: HandModel, pose: Tensor, ordered_pairs: bool = True) -> Tensor:
    """Self-penetration [B] (m): sum over keypoint-sphere pairs of max(0, 2r - d), r = 1 cm on the Shadow Hand.

    `ordered_pairs` counts both (i, j) and (j, i), as the release's loss does (twice `hand.self_penetration`,
    which is the metric and counts each pair once); the release's weight 10 assumes ordered pairs.
    """
    e = hand.self_penetration(pose)
    return 2.0 * e if ordered_pairs else e


def chamfer_loss(pred_points: Tensor, target_points: Tensor) -> Tensor:
    """Hand chamfer [B] (m^2): squared nearest distances summed over both clouds' points (pytorch3d "sum").

    The value of `metrics.hand_chamfer(..., reduction="sum")`.
    """
    forward = nearest_sq_distance(pred_points, target_points).sum(-1)
    return forward + nearest_sq_distance(target_points, pred_points).sum(-1)


def _contact_map(object_points: Tensor, hand_points: Tensor, sharpness: float) -> Tensor:
    # metrics.contact_map's formula on the cheap nearest distance; the clamp keeps sqrt's gradient finite at 0.
    d = nearest_sq_distance(object_points, hand_points).clamp_min(1e-12).sqrt()
    return 1.0 - 2.0 * (torch.sigmoid(sharpness * d) - 0.5)


def contact_map_loss(
    object_points: Tensor,
    pred_hand_points: Tensor,
    target_hand_points: Tensor,
    reduction: str = "mean",
    sharpness: float = 60.0,
) -> Tensor:
    """Contact-map consistency [B] (unitless): (c_pred - c_target)^2 over object points, "mean" or "sum".

    c is `metrics.contact_map` (1 at contact, -> 0 far away). The release averages over points and batch
    (F.mse_loss), which is "mean" here; the paper's formula sums over points. The target map carries no gradient.
    """
    pred = _contact_map(object_points, pred_hand_points, sharpness)
    with torch.no_grad():
        target = _contact_map(object_points, target_hand_points, sharpness)
    return _reduce((pred - target) ** 2, reduction)
