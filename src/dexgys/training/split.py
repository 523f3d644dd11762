"""Validation split: hold out whole *training* objects per category (the test split is never touched).

The release selected checkpoints on the test set; here validation uses objects of the training file that the
networks never see, chosen deterministically from (seed, category, obj_id) alone, so the split does not depend
on record order, on the number of records per object, or on the library versions.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from torch.utils.data import Dataset


@dataclass(frozen=True)
class ObjectSplit:
    """Record indices of the train and validation parts, and the objects of each."""

    train: list[int]
    val: list[int]
    train_objects: list[str]
    val_objects: list[str]

    def summary(self) -> dict[str, Any]:
        """Counts and the held-out object ids (for logs and model.json)."""
        return {
            "train_records": len(self.train),
            "val_records": len(self.val),
            "train_objects": len(self.train_objects),
            "val_objects": sorted(self.val_objects),
        }


def _rank(seed: int, category: str, obj_id: str) -> str:
    return hashlib.sha256(f"{seed}|{category}|{obj_id}".encode()).hexdigest()


def split_objects(records: Sequence[Any], val_fraction: float, seed: int = 0) -> ObjectSplit:
    """Split records (with `cate_id`, `obj_id`) by object within each category.

    Each category with k >= 2 objects gives round(val_fraction * k) of them to validation, at least one when
    val_fraction > 0 and at most k - 1; a category with one object stays in train.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction!r}")
    by_cat: dict[str, set[str]] = {}
    for r in records:
        by_cat.setdefault(r.cate_id, set()).add(r.obj_id)
    val_objs: set[str] = set()
    for cat, objs in by_cat.items():
        k = len(objs)
        if k < 2 or val_fraction == 0.0:
            continue
        n_val = min(max(1, round(val_fraction * k)), k - 1)
        ranked = sorted(objs, key=lambda o: _rank(seed, cat, o))
        val_objs.update(ranked[:n_val])
    train_idx = [i for i, r in enumerate(records) if r.obj_id not in val_objs]
    val_idx = [i for i, r in enumerate(records) if r.obj_id in val_objs]
    all_objs = {r.obj_id for r in records}
    return ObjectSplit(train_idx, val_idx, sorted(all_objs - val_objs), sorted(val_objs))


class IndexSubset(Dataset):
    """A view of some items of a dataset that forwards `set_epoch` (torch's Subset does not)."""

    def __init__(self, dataset: Dataset, indices: Sequence[int]) -> None:
        self.dataset = dataset
        self.indices = list(indices)

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> Any:
        return self.dataset[self.indices[i]]

    def set_epoch(self, epoch: int) -> None:
        """Forward the epoch to the underlying dataset."""
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)
