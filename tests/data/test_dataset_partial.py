"""DexGYSDataset with single-view items (issue 32 item 4): seeded, one side of the object, full items unchanged."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dexgys.data.dataset import DexGYSDataset
from dexgys.hands import load_hand
from dexgys.objects import make_object
from dexgys.objects.io import write_dataset
from dexgys.training.config import DataConfig
from dexgys.training.errors import TrainConfigError


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("partial")
    mug = make_object("mug", 0)
    write_dataset([mug], root / "objects")
    pose = load_hand("shadow").random_pose(1, generator=torch.Generator().manual_seed(0))[0]
    recs = [
        {
            "cate_id": "mug",
            "obj_id": mug.obj_id,
            "action_id": "0001",
            "guidance": "Grip the mug.",
            "dex_grasp": pose.tolist(),
        }
        for _ in range(4)
    ]
    (root / "train.json").write_text(json.dumps(recs))
    return root, mug


def test_partial_items_are_one_side_and_seeded(folder) -> None:
    root, mug = folder
    full = DexGYSDataset(root, "train", objects=root / "objects", n_points=512)
    part = DexGYSDataset(root, "train", objects=root / "objects", n_points=512, partial_share=1.0)
    a, b = part[0], part[0]
    assert torch.equal(a["points"], b["points"]) and a["points"].shape == (512, 3)
    assert a["normals"].shape == (512, 3) and a["part_ids"].shape == (512,)
    # A closed surface's normals cancel out; one side's all lean towards its camera.
    lean = lambda item: float(torch.linalg.vector_norm(item["normals"].mean(0)))  # noqa: E731
    assert lean(a) > lean(full[0]) + 0.2, (lean(a), lean(full[0]))
    # Whole-surface items are what they were before single views existed.
    pts, _, _ = mug.sample_points(512, int(np.random.SeedSequence([0, 0, 0]).generate_state(1)[0]))
    assert torch.equal(full[0]["points"], torch.as_tensor(np.asarray(pts), dtype=torch.float32))


def test_partial_share_is_checked() -> None:
    with pytest.raises(ValueError, match="partial_share"):
        DexGYSDataset.__init__(object.__new__(DexGYSDataset), ".", "train", dof=22, partial_share=2.0)


def test_data_config_observation_keys() -> None:
    from dexgys.training.config import from_dict

    cfg = from_dict({"data": {"observation": "partial", "partial_share": 0.5}})
    assert cfg.data.observation == "partial" and cfg.data.partial_share == 0.5
    with pytest.raises(TrainConfigError, match="observation"):
        from_dict({"data": {"observation": "side"}})
    with pytest.raises(TrainConfigError, match="partial_share"):
        from_dict({"data": {"partial_share": 1.5}})
    assert DataConfig().observation == "full"


def test_partial_finetune_preset() -> None:
    from dexgys.training.config import load_train_config

    cfg, base = load_train_config("cpu_finetune_partial"), load_train_config("cpu_finetune")
    assert cfg.data.observation == "partial" and cfg.data.partial_share == 0.5
    assert cfg.idgc.model == base.idgc.model and cfg.idgc.optim == base.idgc.optim
