"""Choosing human grasps by Q1: per-variant quotas and the selection itself."""

from __future__ import annotations

import pytest
import torch

from dexgys.hands import load_hand
from dexgys.objects import make_object
from dexgys.synthesis.select import select_by_q1, variant_quotas


@pytest.mark.parametrize(
    "variants,keep,expected",
    [
        (list("aabbbbcc"), 4, {"a": 1, "b": 2, "c": 1}),
        (list("abc"), 2, {"a": 1, "b": 1, "c": 0}),  # equal remainders: the variants met first
        (list("aaa"), 5, {"a": 3}),  # never more than there are
        (list("aaabbbbbbb"), 5, {"a": 2, "b": 3}),  # 1.5 and 3.5: largest remainder, then first met
    ],
)
def test_variant_quotas_are_proportional_and_sum_to_keep(variants, keep, expected):
    q = variant_quotas(variants, keep)
    assert q == expected
    assert sum(q.values()) == min(keep, len(variants))


def test_select_by_q1_keeps_the_best_of_each_variant_in_input_order(monkeypatch):
    hand = load_hand("human")
    obj = make_object("mug", 0)
    far = hand.open_pose(1)[0].clone()
    far[:3] += torch.tensor([1.0, 0.0, 0.0])  # a metre away: no contact, Q1 = 0
    records = [{"pose": far.tolist(), "variant": v, "tag": i} for i, v in enumerate("aabb")]
    import dexgys.synthesis.select as sel

    with monkeypatch.context() as m:  # the ranking only; the real metric is checked below
        m.setattr(sel, "grasp_q1", lambda h, pose, o: torch.tensor([0.0, 0.3, 0.2, 0.1]))
        out = select_by_q1(hand, records, obj, 2)
    assert [r["tag"] for r in out] == [1, 2] and [r["q1"] for r in out] == [0.3, 0.2]
    # With the real metric a grasp a metre away has Q1 0, and the record gains the field.
    out = select_by_q1(hand, records[:1], obj, 1)
    assert out[0]["q1"] == 0.0 and out[0]["tag"] == 0
    assert select_by_q1(hand, [], obj, 3) == []
