"""Validation split by training object: deterministic, per category, never splitting an object."""

from __future__ import annotations

import random

import pytest
import torch

from dexgys.data.records import Record
from dexgys.training.split import IndexSubset, split_objects


def _records(objects_per_cat, per_object=3):
    recs = []
    for cat, k in objects_per_cat.items():
        for j in range(k):
            for r in range(per_object):
                recs.append(Record(cat, f"{cat}_{j:04d}", "0001", f"{cat} {j} {r}", [0.0] * 28))
    return recs


def test_split_by_object_within_category():
    recs = _records({"mug": 10, "knife": 4, "apple": 1})
    sp = split_objects(recs, 0.2, seed=0)
    val_objs = set(sp.val_objects)
    assert sum(o.startswith("mug") for o in val_objs) == 2
    assert sum(o.startswith("knife") for o in val_objs) == 1  # round(0.8) = 1
    assert not any(o.startswith("apple") for o in val_objs)  # one object: stays in train
    assert sorted(sp.train + sp.val) == list(range(len(recs)))
    assert {recs[i].obj_id for i in sp.train}.isdisjoint({recs[i].obj_id for i in sp.val})
    assert sp.summary()["val_records"] == len(sp.val) == 3 * len(val_objs)


def test_split_is_deterministic_and_order_free():
    recs = _records({"mug": 10, "knife": 4})
    a = split_objects(recs, 0.3, seed=1)
    shuffled = recs[:]
    random.Random(0).shuffle(shuffled)
    b = split_objects(shuffled, 0.3, seed=1)
    assert a.val_objects == b.val_objects
    assert split_objects(recs, 0.3, seed=2).val_objects != a.val_objects or len(a.val_objects) == 0
    assert split_objects(recs, 0.0).val == []


def test_two_objects_and_bad_fraction():
    recs = _records({"mug": 2})
    assert len(split_objects(recs, 0.9).val_objects) == 1  # at most k - 1
    with pytest.raises(ValueError, match="val_fraction"):
        split_objects(recs, 1.0)


def test_subset_forwards_epoch():
    class DS:
        epoch = 0

        def __len__(self):
            return 5

        def __getitem__(self, i):
            return torch.tensor([i, self.epoch])

        def set_epoch(self, e):
            self.epoch = e

    sub = IndexSubset(DS(), [4, 1])
    sub.set_epoch(3)
    assert len(sub) == 2 and sub[0].tolist() == [4, 3]
