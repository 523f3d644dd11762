"""Hand-object metrics of DexGYS: penetration, contacts and Q1, contact maps, chamfer, diversity."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor

from dexgys.geometry import axis_angle_to_matrix, matrix_to_euler
from dexgys.metrics.q1 import q1

if TYPE_CHECKING:
    from dexgys.hands import HandModel

CONTACT_THRESHOLD = 0.01  # m, DexGraspNet / DexGYS
PENETRATION_THRESHOLD = 0.005  # m, grasps deeper than this get Q1 = 0
HAND_POINTS = 2048
OBJECT_POINTS = 4096


def _object_points(obj: Any, n: int, seed: int, like: Tensor) -> Tensor:
    pts, _, _ = obj.sample_points(n, seed)
    return torch.as_tensor(pts, dtype=like.dtype, device=like.device)


def max_penetration(
    hand: HandModel,
    pose: Tensor,
    obj: Any,
    n_points: int = OBJECT_POINTS,
    seed: int = 0,
    object_points: Tensor | None = None,
) -> Tensor:
    """Pen. [B] (m): the deepest object surface point inside the hand's collision geometry, max(0, -d).

    DexGYS: "the maximal penetration depth from the object point cloud to hand meshes". The object cloud is
    `n_points` area-uniform surface samples (fixed by `seed`) unless `object_points` [P, 3] or [B, P, 3] is given.
    """
    pts = object_points if object_points is not None else _object_points(obj, n_points, seed, pose)
    pts = pts.to(pose)
    if pts.ndim == 2:
        pts = pts.expand(pose.shape[0], -1, -1)
    d = hand.signed_distance(pts, pose)
    return torch.relu(-d).amax(dim=1)


def self_penetration(hand: HandModel, pose: Tensor) -> Tensor:
    """Self-penetration [B] (m): sum over hand keypoint-sphere pairs of max(0, 2r - d) (DexGraspNet's E_spen)."""
    return hand.self_penetration(pose)


def hand_object_contacts(
    hand: HandModel,
    pose: Tensor,
    obj: Any,
    threshold: float = CONTACT_THRESHOLD,
    n_points: int = HAND_POINTS,
    seed: int = 0,
) -> tuple[Tensor, Tensor, Tensor]:
    """Per link, the hand surface point nearest the object: (points [B, L, 3], normals [B, L, 3], mask [B, L]).

    DexGraspNet's rule: a link is in contact when that point's distance to the object is below `threshold`;
    the contact point is its projection onto the object surface and the normal is the object's outward normal.
    """
    pts = hand.surface_points(pose, n=n_points, seed=seed)
    link, _, _ = hand.surface_samples(n_points, seed)
    d, nrm = obj.signed_distance(pts)
    n_links = len(hand.link_names)
    onehot = torch.nn.functional.one_hot(link, n_links).T.bool()  # [L, N]
    dl = torch.where(onehot[None], d[:, None, :], torch.full_like(d[:, None, :], float("inf")))
    dmin, idx = dl.min(dim=2)  # [B, L]
    gather = idx[..., None].expand(-1, -1, 3)
    p = torch.gather(pts, 1, gather)
    n = torch.gather(nrm, 1, gather)
    surface = p - dmin.clamp(min=-1.0, max=1.0)[..., None] * n
    mask = torch.isfinite(dmin) & (dmin < threshold)
    return surface, n, mask


def grasp_q1(
    hand: HandModel,
    pose: Tensor,
    obj: Any,
    contact_threshold: float = CONTACT_THRESHOLD,
    penetration_threshold: float = PENETRATION_THRESHOLD,
    penetration: Tensor | None = None,
) -> Tensor:
    """Q1 [B] of hand grasps on an object (DexGYS / DexGraspNet): contacts within 1 cm, 0 if Pen. > 5 mm.

    Torques are taken about the object's centre, its frame's origin (meshes are bbox-centred).
    `penetration` [B] (m) can pass an already computed `max_penetration`.
    """
    with torch.no_grad():
        p, n, mask = hand_object_contacts(hand, pose, obj, contact_threshold)
        quality = q1(p, n, mask)
        pen = penetration if penetration is not None else max_penetration(hand, pose, obj)
        return torch.where(pen.to(quality) > penetration_threshold, torch.zeros_like(quality), quality)


def nearest_distance(a: Tensor, b: Tensor) -> Tensor:
    """For each point of a [B, N, 3], the Euclidean distance to the nearest point of b [B, M, 3]: [B, N]."""
    return torch.cdist(a, b).amin(dim=2)


def contact_map(object_points: Tensor, hand_points: Tensor, sharpness: float = 60.0) -> Tensor:
    """DexGYS's contact map on object points [B, N]: c = 1 - 2 (sigmoid(60 d) - 0.5), d the distance to the hand.

    1 where the hand touches, falling towards 0 a few centimetres away; d in metres.
    """
    d = nearest_distance(object_points, hand_points)
    return 1.0 - 2.0 * (torch.sigmoid(sharpness * d) - 0.5)


def hand_chamfer(pred_points: Tensor, target_points: Tensor, reduction: str = "sum") -> Tensor:
    """CD [B] (m^2): sum_x min_y |x - y|^2 + sum_y min_x |x - y|^2 (DexGYS eq. of L_chamfer); "mean" averages each side."""
    d = torch.cdist(pred_points, target_points) ** 2
    a, b = d.amin(dim=2), d.amin(dim=1)
    if reduction == "sum":
        return a.sum(1) + b.sum(1)
    if reduction == "mean":
        return a.mean(1) + b.mean(1)
    raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")


def contact_distance(pred_map: Tensor, target_map: Tensor, reduction: str = "sum") -> Tensor:
    """Con. [B]: squared L2 distance between two contact maps on the same object points, sum_i (c_i - c'_i)^2."""
    sq = (pred_map - target_map) ** 2
    if reduction == "sum":
        return sq.sum(-1)
    if reduction == "mean":
        return sq.mean(-1)
    raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")


def diversity_std(poses: Tensor, convention: str = "XYZ") -> dict[str, Tensor]:
    """Diversity of S samples [..., S, 6+J]: std over samples, averaged over dimensions (DGTR / DexGYS).

    Translation in cm, rotation as intrinsic Euler angles (`convention`) in degrees, joints in degrees;
    population standard deviation. Returns {"translation_cm", "rotation_deg", "joints_deg"}, each [...].
    """
    if poses.shape[-1] < 7 or poses.ndim < 2:
        raise ValueError(f"poses must be [..., S, 6 + J], got {tuple(poses.shape)}")
    t = poses[..., :3] * 100.0
    euler = torch.rad2deg(matrix_to_euler(axis_angle_to_matrix(poses[..., 3:6]), convention))
    q = torch.rad2deg(poses[..., 6:])

    def spread(x: Tensor) -> Tensor:
        return x.std(dim=-2, unbiased=False).mean(-1)

    return {"translation_cm": spread(t), "rotation_deg": spread(euler), "joints_deg": spread(q)}
