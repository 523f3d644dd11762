"""A tiny DexGYSNet-format dataset (procedural objects, random hand poses) for tests and smoke runs."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch

from dexgys.data.records import write_records
from dexgys.hands import load_hand
from dexgys.objects import make_object
from dexgys.objects.io import write_dataset

_SENTENCES = (
    "To {act} the {cat}, wrap the whole hand around its {part}.",
    "To {act} the {cat}, pinch its {part} with the thumb and index finger.",
    "To {act} the {cat}, press the thumb on its {part} and curl the other fingers.",
)
_ACTIONS = (("0001", "use"), ("0002", "hold"), ("0003", "lift up"), ("0004", "hand over"))


def write_toy_dataset(
    root: str | Path,
    categories: Sequence[str] = ("mug", "bottle"),
    objects_per_category: int = 2,
    records_per_object: int = 3,
    seed: int = 0,
    hand: str = "shadow",
    test_objects_per_category: int = 1,
) -> Path:
    """Write `<root>/train.json`, `<root>/test.json` and `<root>/objects/` (OakInk layout); returns root.

    Poses are seeded random hand poses near the object (not real grasps): enough to exercise training code.
    """
    root = Path(root)
    model = load_hand(hand)
    g = torch.Generator().manual_seed(seed)
    objs = {
        split: [
            make_object(c, seed * 1000 + k + (500 if split == "test" else 0))
            for c in categories
            for k in range(objects_per_category if split == "train" else test_objects_per_category)
        ]
        for split in ("train", "test")
    }
    write_dataset(objs["train"] + objs["test"], root / "objects")
    for split, assets in objs.items():
        recs = []
        for obj in assets:
            part = obj.part_labels[obj.part_names[0]]
            for r in range(records_per_object):
                act_id, act = _ACTIONS[r % 2]
                pose = model.random_pose(1, generator=g)[0]
                pose[:3] *= 0.5  # keep the palm within about 5 cm of the object's centre
                recs.append(
                    {
                        "cate_id": obj.category,
                        "obj_id": obj.obj_id,
                        "action_id": act_id,
                        "guidance": _SENTENCES[r % len(_SENTENCES)].format(act=act, cat=obj.category, part=part),
                        "dex_grasp": [float(x) for x in pose],
                    }
                )
        write_records(root / f"{split}.json", recs)
    return root
