"""Hand + object point clouds in the paper's P-FID layout: object and hand samples, centred, in the unit sphere."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor

if TYPE_CHECKING:
    from dexgys.hands import HandModel

CLOUD_POINTS = 1024  # per part: the paper's 1024 object + 1024 hand points


def unit_sphere(points: Tensor) -> Tensor:
    """Points [B, N, 3] centred on their centroid and scaled so the farthest lies on the unit sphere.

    Point-E's `normalize_point_clouds`, which the paper's P-FID applies before its feature network.
    """
    centred = points - points.mean(dim=1, keepdim=True)
    radius = centred.norm(dim=-1).amax(dim=1).clamp_min(1e-12)
    return centred / radius[:, None, None]


def object_points(obj: Any, n: int, seed: int, like: Tensor) -> Tensor:
    """n area-uniform object surface samples [n, 3] (fixed by `seed`), in the dtype / device of `like`."""
    pts, _, _ = obj.sample_points(n, seed)
    return torch.as_tensor(pts, dtype=like.dtype, device=like.device)


def label_points(obj_pts: Tensor, hand_pts: Tensor) -> Tensor:
    """[B, P+H, 4]: object points [P, 3] or [B, P, 3] then hand points [B, H, 3], normalised, 4th channel 0 / 1."""
    b = hand_pts.shape[0]
    if obj_pts.ndim == 2:
        obj_pts = obj_pts.expand(b, -1, -1)
    xyz = unit_sphere(torch.cat([obj_pts.to(hand_pts), hand_pts], dim=1))
    flag = torch.cat(
        [
            torch.zeros(obj_pts.shape[1], dtype=xyz.dtype, device=xyz.device),
            torch.ones(hand_pts.shape[1], dtype=xyz.dtype, device=xyz.device),
        ]
    )
    return torch.cat([xyz, flag.expand(b, -1)[..., None]], dim=-1)


def hand_object_cloud(hand: HandModel, pose: Tensor, obj: Any, n: int = CLOUD_POINTS, seed: int = 0) -> Tensor:
    """The P-FID cloud [B, 2n, 4] of grasps `pose` [B, 6+J] on one object: n object then n hand points.

    Object points: `obj.sample_points(n, seed)`; hand points: `hand.surface_points(pose, n, seed)`; both in the
    object frame, then centred on their joint centroid and scaled into the unit sphere (Point-E's normalisation,
    as the paper's P-FID). Channel 3 is 0 for object points and 1 for hand points.
    """
    if pose.ndim != 2:
        raise ValueError(f"pose must be [B, 6+J], got shape {tuple(pose.shape)}")
    hand_pts = hand.surface_points(pose, n=n, seed=seed)
    return label_points(object_points(obj, n, seed, hand_pts), hand_pts)
