"""Choosing which synthesised human grasps go on to retargeting: the ones that can hold the object.

A human grasp whose contacts span no wrench-closing friction cones (Q1 = 0) rarely survives retargeting and
the simulated test (docs/data.md measures 9 % against 50 % for Q1 > 0), and retargeting, settling and
simulating it is most of a build's cost. The builder therefore synthesises more grasps than it keeps and
keeps the best by Q1, within each intent variant so that the intents stay as balanced as synthesis made them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch

from dexgys.metrics.grasp import grasp_q1

if TYPE_CHECKING:  # annotations only: this module loads neither package
    from dexgys.hands import HandModel
    from dexgys.objects import ObjectAsset


def variant_quotas(variants: list[str], keep: int) -> dict[str, int]:
    """How many of `keep` each variant gets: in proportion to its candidates, largest remainders first."""
    counts: dict[str, int] = {}
    for v in variants:
        counts[v] = counts.get(v, 0) + 1
    total = len(variants)
    keep = min(keep, total)
    exact = {v: keep * c / total for v, c in counts.items()}
    quota = {v: int(e) for v, e in exact.items()}
    # Ties go to the variant met first, so the result does not depend on dict or set ordering.
    order = sorted(counts, key=lambda v: (-(exact[v] - quota[v]), variants.index(v)))
    for v in order[: keep - sum(quota.values())]:
        quota[v] += 1
    return quota


def select_by_q1(hand: HandModel, records: list[dict[str, Any]], obj: ObjectAsset, keep: int) -> list[dict[str, Any]]:
    """The `keep` records with the highest Q1 of the `hand` grasp on `obj`, per variant; each gains "q1".

    Records keep their original order; equal Q1 keeps the earlier record.
    """
    if not records:
        return []
    pose = torch.tensor([r["pose"] for r in records], dtype=hand.dtype, device=hand.device)
    q = grasp_q1(hand, pose, obj).double().cpu().tolist()
    variants = [str(r.get("variant")) for r in records]
    quota = variant_quotas(variants, keep)
    chosen: set[int] = set()
    for v, k in quota.items():
        idx = [i for i, x in enumerate(variants) if x == v]
        idx.sort(key=lambda i: (-q[i], i))
        chosen.update(idx[:k])
    return [{**records[i], "q1": round(q[i], 6)} for i in sorted(chosen)]
