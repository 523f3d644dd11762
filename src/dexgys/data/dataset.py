"""A torch Dataset over DexGYSNet files — the real release or ours — with object point sampling.

Files: `<root>/<split>.json` (the code's name) or `<root>/<split>_with_guide_v2.1.json` (the README's name);
`guidance` or the older `guidence`. Objects come from an OakInk-style shape folder (`objects=`), loaded once
per obj_id. Test-time targets: the official grouping (same obj_id and action_id) or the paper's (also the
same contact parts, from the extras file or recomputed from the grasps).
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from dexgys.data.contacts import contact_info
from dexgys.data.records import Record, RecordError, read_records
from dexgys.hands import load_hand
from dexgys.objects import load_object
from dexgys.objects.views import random_camera, single_view_sample

SPLIT_FILES = ("{split}.json", "{split}_with_guide_v2.1.json")
EXTRAS_FILE = "{split}_extras.json"


def record_key(rec: Record) -> str:
    """A stable key of a record (obj_id, action_id, guidance and the grasp rounded to 1e-6)."""
    grasp = ",".join(f"{x:.6f}" for x in rec.dex_grasp)
    return hashlib.sha1(f"{rec.obj_id}|{rec.action_id}|{rec.guidance}|{grasp}".encode()).hexdigest()[:16]


def split_path(root: str | Path, split: str) -> Path:
    """The record file of a split, by either of DexGYSNet's names."""
    root = Path(root)
    for pattern in SPLIT_FILES:
        p = root / pattern.format(split=split)
        if p.is_file():
            return p
    raise RecordError(f"{root}: no {' or '.join(p.format(split=split) for p in SPLIT_FILES)}")


class DexGYSDataset(Dataset):
    """Records of one split, each with a fresh (seeded) object point cloud: the whole surface, or for a share
    `partial_share` of the items the single view of a seeded random camera (`dexgys.objects.views`).

    Items are dicts: `pose` [6 + J] float32, `points` [n, 3], `normals` [n, 3], `part_ids` [n], `guidance`,
    `cate_id`, `obj_id`, `action_id`, `index`.
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        objects: str | Path | None = None,
        n_points: int = 4096,
        hand: str = "shadow",
        seed: int = 0,
        cache_objects: int = 64,
        dof: int | None = None,
        partial_share: float = 0.0,
    ) -> None:
        if split not in ("train", "test", "val"):
            raise ValueError(f"split must be 'train', 'test' or 'val', got {split!r}")
        if not 0.0 <= partial_share <= 1.0:
            raise ValueError(f"partial_share must be in [0, 1], got {partial_share!r}")
        self.root = Path(root)
        self.split = split
        self.path = split_path(root, split)
        if dof is None:
            dof = load_hand(hand).dof
        self.records: list[Record] = read_records(self.path, dof=dof)
        self.objects = Path(objects) if objects is not None else None
        self.n_points = n_points
        self.partial_share = partial_share  # share of items seen from one seeded random camera (a single view)
        self.hand = hand
        self.seed = seed
        self.epoch = 0
        self._cache: OrderedDict[str, Any] = OrderedDict()
        self._cache_size = cache_objects
        extras = self.root / EXTRAS_FILE.format(split=split)
        self.extras: dict[str, dict] = json.loads(extras.read_text()) if extras.is_file() else {}

    def __len__(self) -> int:
        return len(self.records)

    def set_epoch(self, epoch: int) -> None:
        """Point clouds are resampled per epoch, deterministically from (seed, epoch, index)."""
        self.epoch = epoch

    def object(self, obj_id: str):
        """The ObjectAsset of an obj_id (LRU-cached)."""
        if obj_id in self._cache:
            self._cache.move_to_end(obj_id)
            return self._cache[obj_id]

        obj = load_object(obj_id, root=self.objects) if self.objects is not None else load_object(obj_id)
        self._cache[obj_id] = obj
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return obj

    def __getitem__(self, index: int) -> dict[str, Any]:
        rec = self.records[index]
        obj = self.object(rec.obj_id)
        seed = int(np.random.SeedSequence([self.seed, self.epoch, index]).generate_state(1)[0])
        rng = np.random.default_rng(seed)
        if self.partial_share > 0 and rng.random() < self.partial_share:
            pts, nrm, parts = single_view_sample(obj, random_camera(obj, rng), self.n_points, rng)
        else:
            pts, nrm, parts = obj.sample_points(self.n_points, seed)
        return {
            "pose": torch.tensor(rec.dex_grasp, dtype=torch.float32),
            "points": torch.as_tensor(np.asarray(pts), dtype=torch.float32),
            "normals": torch.as_tensor(np.asarray(nrm), dtype=torch.float32),
            "part_ids": torch.as_tensor(np.asarray(parts), dtype=torch.long),
            "guidance": rec.guidance,
            "cate_id": rec.cate_id,
            "obj_id": rec.obj_id,
            "action_id": rec.action_id,
            "index": index,
        }

    def contact_parts(self, index: int) -> tuple[tuple[str, str], ...]:
        """(finger, part) pairs of a record: from the extras file, else recomputed from its grasp."""
        rec = self.records[index]
        extra = self.extras.get(record_key(rec))
        if extra is not None and "contacts" in extra:
            fingers = extra["contacts"]
        else:
            hand = load_hand(self.hand)
            pose = torch.tensor([rec.dex_grasp], dtype=hand.dtype)
            fingers = contact_info(hand, pose, self.object(rec.obj_id))[0].fingers
        return tuple(sorted((f, p) for f, p in fingers.items() if p is not None))

    def target_groups(self, mode: str = "official") -> dict[tuple, list[int]]:
        """Test-time target groups: 'official' = (cate_id, obj_id, action_id); 'paper' adds the contact parts."""
        if mode not in ("official", "paper"):
            raise ValueError(f"mode must be 'official' or 'paper', got {mode!r}")
        groups: dict[tuple, list[int]] = {}
        for i, r in enumerate(self.records):
            key: tuple = (r.cate_id, r.obj_id, r.action_id)
            if mode == "paper":
                key = key + (self.contact_parts(i),)
            groups.setdefault(key, []).append(i)
        return groups
