"""What a query asks (from the extras or the words) and the swap test, on a small made-up dataset."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dexgys.data.dataset import record_key
from dexgys.data.records import Record
from dexgys.inference.intent_eval import QueryIntent, intent_scores, partner, query_intent, swap_test
from dexgys.objects import make_object

MUG = make_object("mug", 0)


class FakeDataset:
    """The parts of DexGYSDataset that intent_eval reads."""

    def __init__(self, records: list[Record], extras: dict[str, dict]) -> None:
        self.records, self.extras = records, extras

    def object(self, obj_id: str):
        return MUG


def _rec(text: str, x: float = 0.0) -> Record:
    return Record("mug", MUG.obj_id, "0001", text, [x] + [0.0] * 27)


def test_query_intent_reads_stated_then_contacts_then_the_words() -> None:
    a, b, c = _rec("A"), _rec("B"), _rec("Grab the mug from above by its handle with your thumb and index finger.")
    ds = FakeDataset(
        [a, b, c],
        {
            record_key(a): {"stated": {"mentions": [["handle", ["thumb", "index"]]], "approach": "side"}},
            record_key(b): {"contacts": {"thumb": "body", "index": None, "middle": "body"}},
        },
    )
    assert query_intent(ds, 0) == QueryIntent((("index", "handle"), ("thumb", "handle")), "side")
    assert query_intent(ds, 1) == QueryIntent((("middle", "body"), ("thumb", "body")), None)
    assert query_intent(ds, 2) == QueryIntent((("index", "handle"), ("thumb", "handle")), "above")


def test_partner_is_the_most_different_sentence_of_the_same_object() -> None:
    recs = [_rec("A"), _rec("B"), _rec("C")]
    ds = FakeDataset(
        recs,
        {
            record_key(recs[0]): {"stated": {"mentions": [["handle", ["thumb", "index"]]]}},
            record_key(recs[1]): {"stated": {"mentions": [["handle", ["thumb"]], ["body", ["index"]]]}},
            record_key(recs[2]): {"stated": {"mentions": [["body", ["middle", "ring"]]]}},
        },
    )
    qs = [(0, "A", [0]), (1, "B", [1]), (2, "C", [2])]
    assert partner(ds, qs, 0) == 2 and partner(ds, qs, 2) == 0
    assert partner(ds, qs[:1], 0) is None
    # A subsample's query finds its partner among all the split's queries (indices into those).
    assert partner(ds, qs[:1], 0, among=qs) == 2 and partner(ds, qs[2:], 0, among=qs) == 0


@dataclass
class _Res:
    poses: torch.Tensor


class FakeGenerator:
    """Sentence A's grasps sit on A's record, B's on B's: a model that listens."""

    def __init__(self, hand) -> None:
        self.hand = hand

    def generate(self, obj, text, n, seed, **kw):
        x = {"A": 0.0, "B": 0.05}[text]
        return _Res(torch.tensor([[x] + [0.0] * 27] * n))


def test_swap_test_counts_the_own_sentence_nearer() -> None:
    from dexgys.hands import load_hand

    hand = load_hand("shadow")
    recs = [_rec("A", 0.0), _rec("B", 0.05)]
    ds = FakeDataset(
        recs,
        {
            record_key(recs[0]): {"stated": {"mentions": [["handle", ["thumb"]]]}},
            record_key(recs[1]): {"stated": {"mentions": [["body", ["index"]]]}},
        },
    )
    qs = [(0, "A", [0]), (1, "B", [1])]

    def dist(p, t):
        return (p[:, None, :3] - t[None, :, :3]).norm(dim=-1).min(1).values

    out = swap_test(
        FakeGenerator(hand), ds, qs, n=2, seed=0, generate_kw={}, chamfer=dist, contact_gap=lambda p, t, o: dist(p, t)
    )
    assert out["pairs"] == 2 and out["own_nearer_cd"] == 1.0 and out["own_nearer_con"] == 1.0
    assert abs(out["set_translation_cm"] - 5.0) < 1e-5 and out["set_rotation_deg"] == 0.0
    one = swap_test(
        FakeGenerator(hand),
        ds,
        qs[:1],
        n=2,
        seed=0,
        generate_kw={},
        chamfer=dist,
        contact_gap=lambda p, t, o: dist(p, t),
        among=qs,
    )
    assert one["pairs"] == 1 and one["rows"][0]["partner"] == "B" and one["own_nearer_cd"] == 1.0
    assert (
        swap_test(
            FakeGenerator(hand),
            ds,
            qs[:1],
            n=2,
            seed=0,
            generate_kw={},
            chamfer=dist,
            contact_gap=lambda p, t, o: dist(p, t),
        )["pairs"]
        == 0
    )


def test_intent_scores_keep_empty_lists_for_what_is_not_asked() -> None:
    from dexgys.hands import load_hand

    hand = load_hand("shadow")
    poses = torch.zeros(2, 28)
    out = intent_scores(hand, poses, MUG, QueryIntent(()))
    assert out == {"named_share": [], "named_all": [], "approach_ok": []}
    out = intent_scores(hand, poses, MUG, QueryIntent((("index", "handle"),), "side"))
    assert len(out["named_share"]) == 2 and out["approach_ok"] == [1.0, 1.0]
