"""A deterministic software renderer of hand + object for the dexgys FID: three orthographic depth + mask views.

The image of one grasp is [6, R, R] (R = 64), channels in pairs per view, views in the order front, side, top:
- channel 2k: the visible surface's nearness to the camera, 0.1 (far side of the unit sphere) .. 1.0 (near side),
  0 where no surface is seen (background);
- channel 2k + 1: 1 where the visible surface is the hand, 0 where it is the object or background.
The scene is dense surface samples of hand and object (`RENDER_POINTS` each) in the object frame, centred on their
joint centroid and scaled into the unit sphere (as the P-FID cloud), so the image does not depend on object size.
Cameras are orthographic, looking at the origin, the image spanning [-1, 1] on both axes (object frame, z up):
- front: from -y, image right = +x, image up = +z;
- side: from +x, image right = +y, image up = +z;
- top: from +z, image right = +x, image up = +y.
Each sample is splatted to its pixel with a z-buffer (nearest sample wins), then a 3 x 3 max filter on the
nearness closes the holes between samples (a nearest-surface splat of one pixel radius). Pure torch, no OpenGL.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch
import torch.nn.functional as F
from torch import Tensor

from dexgys.metrics.clouds import object_points, unit_sphere

if TYPE_CHECKING:
    from dexgys.hands import HandModel

RENDER_POINTS = 4096  # surface samples per part (hand, object)
RESOLUTION = 64
VIEWS = ("front", "side", "top")
# Per view: (image-right axis, image-up axis, toward-camera axis, sign of that axis).
_AXES = {"front": (0, 2, 1, -1.0), "side": (1, 2, 0, 1.0), "top": (0, 1, 2, 1.0)}
_NEAR_FLOOR = 0.1  # nearness of the farthest possible surface, so that it stays distinct from background (0)


def _zbuffer(points: Tensor, view: str, res: int) -> Tensor:
    """Nearness image [B, res, res] of normalised points [B, N, 3] seen from `view` (0 = background)."""
    right, up, toward, sign = _AXES[view]
    b, n, _ = points.shape
    col = ((points[..., right] + 1.0) * 0.5 * res).floor().long().clamp(0, res - 1)
    row = (res - 1) - ((points[..., up] + 1.0) * 0.5 * res).floor().long().clamp(0, res - 1)
    near = _NEAR_FLOOR + (1.0 - _NEAR_FLOOR) * (sign * points[..., toward] + 1.0).clamp(0.0, 2.0) * 0.5
    flat = (torch.arange(b, device=points.device)[:, None] * (res * res) + row * res + col).reshape(-1)
    img = torch.zeros(b * res * res, dtype=points.dtype, device=points.device)
    # amax is order-independent, so the z-buffer is deterministic however the scatter is scheduled.
    img = img.scatter_reduce(0, flat, near.reshape(-1), reduce="amax", include_self=True)
    img = img.view(b, 1, res, res)
    return F.max_pool2d(img, kernel_size=3, stride=1, padding=1).view(b, res, res)


def render_views(object_pts: Tensor, hand_pts: Tensor, res: int = RESOLUTION) -> Tensor:
    """Render normalised object [B, P, 3] and hand [B, H, 3] samples to the [B, 6, res, res] image (module doc)."""
    chans = []
    for view in VIEWS:
        obj_near = _zbuffer(object_pts, view, res)
        hand_near = _zbuffer(hand_pts, view, res)
        visible = torch.maximum(obj_near, hand_near)
        is_hand = (hand_near >= obj_near) & (hand_near > 0)
        chans += [visible, is_hand.to(visible.dtype)]
    return torch.stack(chans, dim=1)


def hand_object_render(
    hand: HandModel, pose: Tensor, obj: Any, n: int = RENDER_POINTS, seed: int = 0, res: int = RESOLUTION
) -> Tensor:
    """The FID image [B, 6, res, res] of grasps `pose` [B, 6+J] on one object (module doc for the layout).

    Samples: `obj.sample_points(n, seed)` and `hand.surface_points(pose, n, seed)`, centred and scaled together.
    """
    if pose.ndim != 2:
        raise ValueError(f"pose must be [B, 6+J], got shape {tuple(pose.shape)}")
    hand_pts = hand.surface_points(pose, n=n, seed=seed)
    return render_points(object_points(obj, n, seed, hand_pts), hand_pts, res)


def render_points(obj_pts: Tensor, hand_pts: Tensor, res: int = RESOLUTION) -> Tensor:
    """Normalise object [P, 3] or [B, P, 3] and hand [B, H, 3] samples together (unit sphere), then render them."""
    b, p = hand_pts.shape[0], obj_pts.shape[-2]
    if obj_pts.ndim == 2:
        obj_pts = obj_pts.expand(b, -1, -1)
    xyz = unit_sphere(torch.cat([obj_pts.to(hand_pts), hand_pts], dim=1))
    return render_views(xyz[:, :p], xyz[:, p:], res)
