"""DexGYSDataset on fixtures with the real release's field names and an OakInk-layout folder."""

import json

import pytest
import torch

from dexgys.data.dataset import DexGYSDataset, record_key
from dexgys.data.records import RecordError, read_records, write_records
from dexgys.hands import load_hand
from dexgys.objects import make_object
from dexgys.objects.io import write_dataset


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    root = tmp_path_factory.mktemp("oakink")
    objs = [make_object("mug", 0), make_object("bottle", 1)]
    write_dataset(objs, root)
    return root, objs


def _records(objs, spelling="guidance", n=3):
    hand = load_hand("shadow")
    g = torch.Generator().manual_seed(0)
    out = []
    for i in range(n):
        obj = objs[i % len(objs)]
        pose = hand.random_pose(1, generator=g)[0]
        out.append(
            {
                "cate_id": obj.category,
                "obj_id": obj.obj_id,
                "action_id": "0001" if i < 2 else "0002",
                spelling: f"To use a {obj.category}, grip it.",
                "dex_grasp": pose.tolist(),
            }
        )
    return out


@pytest.mark.parametrize("name,spelling", [("train.json", "guidance"), ("train_with_guide_v2.1.json", "guidence")])
def test_loads_release_layout(tmp_path, shapes, name, spelling):
    root, objs = shapes
    (tmp_path / name).write_text(json.dumps(_records(objs, spelling)))
    ds = DexGYSDataset(tmp_path, "train", objects=root, n_points=512)
    assert len(ds) == 3
    item = ds[0]
    assert item["pose"].shape == (28,) and item["points"].shape == (512, 3) and item["part_ids"].shape == (512,)
    assert item["guidance"].startswith("To use a mug")
    assert torch.equal(ds[0]["points"], item["points"])  # same epoch and index -> same points
    ds.set_epoch(1)
    assert not torch.equal(ds[0]["points"], item["points"])  # fresh points per epoch
    groups = ds.target_groups("official")
    assert sorted(len(v) for v in groups.values()) == [1, 1, 1]


def test_paper_grouping_uses_contacts(tmp_path, shapes):
    root, objs = shapes
    recs = _records(objs, n=4)
    recs[3]["obj_id"], recs[3]["cate_id"], recs[3]["action_id"] = recs[0]["obj_id"], recs[0]["cate_id"], "0001"
    (tmp_path / "test.json").write_text(json.dumps(recs))
    ds = DexGYSDataset(tmp_path, "test", objects=root, n_points=64)
    extras = {
        record_key(ds.records[0]): {"contacts": {"thumb": "body", "index": "handle"}},
        record_key(ds.records[3]): {"contacts": {"thumb": "handle"}},
    }
    (tmp_path / "test_extras.json").write_text(json.dumps(extras))
    ds = DexGYSDataset(tmp_path, "test", objects=root, n_points=64)
    official = ds.target_groups("official")
    paper = ds.target_groups("paper")
    assert max(len(v) for v in official.values()) == 2 and max(len(v) for v in paper.values()) == 1


def test_malformed_record_names_index_and_field(tmp_path, shapes):
    root, objs = shapes
    recs = _records(objs)
    recs[1]["dex_grasp"] = recs[1]["dex_grasp"][:20]
    (tmp_path / "train.json").write_text(json.dumps(recs))
    with pytest.raises(RecordError, match=r"record 1: field `dex_grasp` has 20 numbers, expected 28"):
        DexGYSDataset(tmp_path, "train", objects=root)


def test_missing_split_file(tmp_path):
    with pytest.raises(RecordError, match="train.json or train_with_guide_v2.1.json"):
        DexGYSDataset(tmp_path, "train")


def test_round_trip(tmp_path, shapes):
    _, objs = shapes
    recs = _records(objs)
    write_records(tmp_path / "a.json", recs)
    back = read_records(tmp_path / "a.json", dof=22)
    assert [r.to_dict() for r in back] == recs
