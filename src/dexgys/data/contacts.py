"""Contact information: which object part each finger touches, from the hand's contact anchors (paper §3.3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dexgys.metrics.intent import finger_part_distances

DEFAULT_THRESHOLD = 0.01  # m: an anchor within 1 cm of a part's surface touches it

__all__ = ["DEFAULT_THRESHOLD", "ContactInfo", "contact_info", "finger_part_distances", "part_point_cloud"]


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


def contact_info(
    hand,
    pose: torch.Tensor,
    obj,
    threshold: float = DEFAULT_THRESHOLD,
    n_points: int = 4096,
    seed: int = 0,
    include_palm: bool = False,
) -> list[ContactInfo]:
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
