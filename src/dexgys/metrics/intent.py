"""Intent metrics: does a grasp do what its sentence asked (which finger on which part, from which side)?

- `finger_part_distances`: each finger's (and the palm's) distance to each part of a part-labelled object, from
  the hand's contact anchors (the measure the dataset's contact information is made with).
- `named_contact_scores`: per grasp, the share of the sentence's finger -> part contacts that hold at 1 cm, and
  whether all of them do.
- `approach_of` / `approach_scores`: the direction the hand comes from, read off the palm's facing direction in
  the object frame (z up): "above" (palm facing down within 45 degrees), "below" (up), "side" (within 30
  degrees of horizontal), None between; the builder labels sentences with the same function.
- `set_distance`: how far apart two sets of grasps made from the same noise are (root translation, rotation).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from dexgys.geometry import axis_angle_to_matrix

CONTACT_HOLDS = 0.01  # m: a named contact holds when the finger comes this close to the part
APPROACHES = ("above", "below", "side")
_ABOVE_COS = float(np.cos(np.radians(45.0)))  # palm within 45 degrees of straight down / up
_SIDE_SIN = float(np.sin(np.radians(30.0)))  # palm within 30 degrees of horizontal


def finger_part_distances(
    hand: Any, pose: Tensor, points: np.ndarray, part_ids: np.ndarray, n_parts: int
) -> tuple[list[str], np.ndarray]:
    """Distance from each finger (and palm) to each part: (names, [B, F, n_parts]), min over its anchors."""
    anchors = hand.contact_anchors(pose).detach().to(torch.float64)  # [B, A, 3]
    pts = torch.as_tensor(points, dtype=torch.float64, device=anchors.device)
    d = torch.cdist(anchors, pts[None].expand(anchors.shape[0], -1, -1))  # [B, A, N]
    ids = torch.as_tensor(part_ids, device=anchors.device)
    per_part = torch.full(
        (anchors.shape[0], anchors.shape[1], n_parts), float("inf"), dtype=torch.float64, device=anchors.device
    )
    for p in range(n_parts):
        sel = ids == p
        if bool(sel.any()):
            per_part[:, :, p] = d[:, :, sel].min(dim=-1).values
    names = list(dict.fromkeys(hand.anchor_fingers))  # finger order of the hand, palm where it has anchors
    groups = np.array(hand.anchor_fingers)
    out = torch.stack([per_part[:, torch.as_tensor(np.nonzero(groups == f)[0])].min(dim=1).values for f in names], 1)
    return names, out.cpu().numpy()


def named_contact_scores(
    hand: Any,
    poses: Tensor,
    obj: Any,
    named: Sequence[tuple[str, str]],
    threshold: float = CONTACT_HOLDS,
    n_points: int = 4096,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Per grasp [M]: the share of `named` (finger, part) contacts within `threshold`, and whether all hold.

    A finger the hand does not have (e.g. "little" on a four-finger hand) or a part the object lacks counts as
    not holding. With nothing named every grasp scores nan / False.
    """
    m = poses.shape[0]
    if not named:
        return np.full(m, np.nan), np.zeros(m, dtype=bool)
    pts, _, parts = obj.sample_points(n_points, seed)
    names, dist = finger_part_distances(hand, poses, np.asarray(pts), np.asarray(parts), len(obj.part_names))
    held = np.zeros((m, len(named)), dtype=bool)
    for k, (finger, part) in enumerate(named):
        if finger in names and part in obj.part_names:
            held[:, k] = dist[:, names.index(finger), obj.part_names.index(part)] <= threshold
    # asarray: numpy's stubs type a reduction as "scalar or array"; over axis 1 of [M, K] it is an array [M].
    return held.mean(1), np.asarray(held.all(1))


def palm_direction(hand: Any, poses: Tensor) -> np.ndarray:
    """The direction the palm faces, in the object frame: [M, 3] unit vectors."""
    rot = axis_angle_to_matrix(poses[:, 3:6].double())
    n = torch.as_tensor(hand.config.palm_normal, dtype=torch.float64)
    d = rot @ (n / n.norm())
    return d.cpu().numpy()


def approach_of(hand: Any, poses: Tensor) -> list[str | None]:
    """Per grasp, where the hand comes from ("above", "below", "side") or None when it is in between."""
    out: list[str | None] = []
    for z in palm_direction(hand, poses)[:, 2]:
        if z <= -_ABOVE_COS:
            out.append("above")  # the palm faces down: the hand is over the object
        elif z >= _ABOVE_COS:
            out.append("below")
        elif abs(z) <= _SIDE_SIN:
            out.append("side")
        else:
            out.append(None)
    return out


def approach_scores(hand: Any, poses: Tensor, stated: str) -> np.ndarray:
    """Per grasp [M]: whether the hand comes from the `stated` direction."""
    if stated not in APPROACHES:
        raise ValueError(f"approach must be one of {APPROACHES}, got {stated!r}")
    return np.array([a == stated for a in approach_of(hand, poses)], dtype=bool)


def set_distance(a: Tensor, b: Tensor) -> dict[str, float]:
    """Mean root distance (cm) and rotation angle (degrees) between grasps a[i] and b[i] [M, 6 + J]."""
    if a.shape != b.shape:
        raise ValueError(f"sets must have the same shape, got {tuple(a.shape)} and {tuple(b.shape)}")
    t = (a[:, :3] - b[:, :3]).double().norm(dim=1).mean() * 100
    ra, rb = axis_angle_to_matrix(a[:, 3:6].double()), axis_angle_to_matrix(b[:, 3:6].double())
    cos = ((ra.transpose(1, 2) @ rb).diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2
    ang = torch.rad2deg(torch.arccos(cos.clamp(-1, 1))).mean()
    return {"translation_cm": float(t), "rotation_deg": float(ang)}
