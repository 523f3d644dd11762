"""Contact information: which object part each finger touches, from the hand's contact anchors (paper §3.3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

DEFAULT_THRESHOLD = 0.01  # m: an anchor within 1 cm of a part's surface touches it


@dataclass(frozen=True)
class ContactInfo:
    """Per finger (and the palm), the part it touches, or None."""

    fingers: dict[str, str | None]

    def touching(self) -> dict[str, str]:
        """Only the fingers that touch something."""
        return {f: p for f, p in self.fingers.items() if p is not None}

    def by_part(self) -> dict[str, list[str]]:
        """Part -> fingers touching it, in finger order."""
        out: dict[str, list[str]] = {}
        for f, p in self.fingers.items():
            if p is not None:
                out.setdefault(p, []).append(f)
        return out

    def to_json(self) -> dict[str, str | None]:
        """A plain dict for JSON files."""
        return dict(self.fingers)


def part_point_cloud(obj, n: int = 4096, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Surface points of an object and their part ids (for contact queries)."""
    pts, _, parts = obj.sample_points(n, seed)
    return np.asarray(pts, dtype=np.float64), np.asarray(parts, dtype=np.int64)


def finger_part_distances(hand, pose: torch.Tensor, points: np.ndarray, part_ids: np.ndarray,
                          n_parts: int) -> tuple[list[str], np.ndarray]:
    """Distance from each finger (and palm) to each part: (names, [B, F, n_parts]), min over its anchors."""
    anchors = hand.contact_anchors(pose).detach().to(torch.float64)  # [B, A, 3]
    pts = torch.as_tensor(points, dtype=torch.float64, device=anchors.device)
    d = torch.cdist(anchors, pts[None].expand(anchors.shape[0], -1, -1))  # [B, A, N]
    ids = torch.as_tensor(part_ids, device=anchors.device)
    per_part = torch.full((anchors.shape[0], anchors.shape[1], n_parts), float("inf"), dtype=torch.float64,
                          device=anchors.device)
    for p in range(n_parts):
        sel = ids == p
        if bool(sel.any()):
            per_part[:, :, p] = d[:, :, sel].min(dim=-1).values
    names = list(dict.fromkeys(hand.anchor_fingers))  # finger order of the hand, palm where it has anchors
    groups = np.array(hand.anchor_fingers)
    out = torch.stack([per_part[:, torch.as_tensor(np.nonzero(groups == f)[0])].min(dim=1).values for f in names], 1)
    return names, out.cpu().numpy()


def contact_info(hand, pose: torch.Tensor, obj, threshold: float = DEFAULT_THRESHOLD, n_points: int = 4096,
                 seed: int = 0, include_palm: bool = False) -> list[ContactInfo]:
    """For each pose of the batch: each finger's touched part (the nearest part within `threshold`), or None."""
    points, part_ids = part_point_cloud(obj, n_points, seed)
    names, dist = finger_part_distances(hand, pose, points, part_ids, len(obj.part_names))
    out = []
    for b in range(dist.shape[0]):
        fingers: dict[str, str | None] = {}
        for i, f in enumerate(names):
            if f == "palm" and not include_palm:
                continue
            j = int(np.argmin(dist[b, i]))
            fingers[f] = obj.part_names[j] if dist[b, i, j] <= threshold else None
        out.append(ContactInfo(fingers))
    return out
