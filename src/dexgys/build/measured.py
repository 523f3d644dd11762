"""What may be said about a grasp, measured on it: contacts, fingertips, grasp type, approach, parts kept away from.

The builder writes sentences from these facts only (`dexgys.language.grounded_guidance`), so every phrase of the
training data is true of the grasp it describes; the evaluation reads the same facts back from the extras to
score whether a model's grasp does what its sentence says (`dexgys.inference.intent_eval`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from dexgys.metrics.intent import approach_of

TOUCH = 0.01  # m: a finger segment touches a part within this (the contact information's threshold)
AWAY = 0.03  # m: a part no anchor of the hand comes within this of is one the grasp keeps away from
LONG_FINGERS = ("index", "middle", "ring", "little")


def _confirmed(grasp_type: str | None, touching: set[str]) -> str | None:
    """The synthesis variant's grasp type if the grasp's contacts look like it, else None (not to be stated)."""
    long_touch = touching & set(LONG_FINGERS)
    if grasp_type == "power_wrap":
        ok = len(long_touch) >= 2 and ("thumb" in touching or "palm" in touching) and len(touching) >= 3
    elif grasp_type == "precision_pinch":
        ok = {"thumb", "index"} <= touching and len(touching - {"palm"}) <= 3 and "palm" not in touching
    elif grasp_type == "tripod":
        ok = {"thumb", "index", "middle"} <= touching and len(touching - {"palm"}) <= 4 and "palm" not in touching
    elif grasp_type == "hook":
        ok = "thumb" not in touching and "palm" not in touching and len(long_touch) >= 2
    elif grasp_type == "index_press":
        ok = "index" in touching
    elif grasp_type == "lateral_pinch":
        ok = "thumb" in touching and "index" in touching
    else:
        ok = False
    return grasp_type if ok else None


def measure_facts(
    hand: Any,
    pose: torch.Tensor,
    obj: Any,
    by_part: dict[str, list[str]],
    action_id: str,
    grasp_type: str | None,
    n_points: int = 4096,
    seed: int = 0,
) -> dict[str, Any]:
    """The facts of one grasp [6 + J] (the fields of `GraspFacts`): measured, or None where not clear."""
    pose = pose.reshape(1, -1).to(hand.dtype)
    pts, _, parts = obj.sample_points(n_points, seed)
    pts = torch.as_tensor(np.asarray(pts), dtype=torch.float64)
    parts = np.asarray(parts)
    anchors = hand.contact_anchors(pose)[0].detach().double()  # [A, 3]
    d = torch.cdist(anchors, pts).numpy()  # [A, N]
    fingers = np.array(hand.anchor_fingers)
    segments = np.array(hand.anchor_segments)
    tips_only = []
    for part, names in by_part.items():
        on = d[:, parts == obj.part_names.index(part)].min(1) <= TOUCH  # [A]
        for f in names:
            segs = set(segments[(fingers == f) & on].tolist())
            if segs == {"distal"}:
                tips_only.append(f)
    touched = set(by_part)
    nearest = {p: float(d[:, parts == i].min()) for i, p in enumerate(obj.part_names) if (parts == i).any()}
    avoid = tuple(p for p in obj.part_names if p not in touched and nearest.get(p, 0.0) > AWAY)
    touching = {f for names in by_part.values() for f in names}
    return {
        "category": obj.category,
        "action_id": action_id,
        "by_part": {p: tuple(f) for p, f in by_part.items()},
        "tips_only": frozenset(tips_only),
        "grasp_type": _confirmed(grasp_type, touching),
        "approach": approach_of(hand, pose)[0],
        "avoid": avoid,
        "part_words": dict(obj.part_labels),
    }
