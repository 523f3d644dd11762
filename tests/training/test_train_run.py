"""The pipeline with the real (tiny) IDGC and QGC: exact resume of a stage, the QGC/IDGC consistency guard."""

from __future__ import annotations

import pytest
import torch

from dexgys.training.config import load_train_config
from dexgys.training.errors import TrainError
from dexgys.training.toy import write_toy_dataset
from dexgys.training.trainer import latest_checkpoint, load_checkpoint


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    pytest.importorskip("dexgys.models.text")
    data = write_toy_dataset(tmp_path_factory.mktemp("run") / "data", records_per_object=2)
    return load_train_config("toy").with_overrides(root=data, max_steps=4)


def test_idgc_resume_is_exact(cfg, tmp_path):
    from dexgys.training.run import train_idgc

    train_idgc(cfg, tmp_path / "full", progress=False)
    train_idgc(cfg, tmp_path / "cut", progress=False, stop_after=2)
    with pytest.raises(TrainError, match="is not empty; pass --resume"):
        train_idgc(cfg, tmp_path / "cut", progress=False)
    train_idgc(cfg, tmp_path / "cut", resume=True, progress=False)
    a = load_checkpoint(latest_checkpoint(tmp_path / "full"))
    b = load_checkpoint(latest_checkpoint(tmp_path / "cut"))
    assert a["step"] == b["step"] == 4
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    changed = load_train_config("toy").with_overrides(root=cfg.data.root, max_steps=4)
    d = changed.to_dict()
    d["idgc"]["optim"]["lr"] = 5e-4
    from dexgys.training.config import from_dict

    with pytest.raises(TrainError, match=r"config differs from the run's .* in idgc.optim.lr"):
        train_idgc(from_dict(d), tmp_path / "cut", resume=True, progress=False)


def test_qgc_refuses_pairs_of_another_idgc(cfg, tmp_path):
    from dexgys.training.run import train_idgc, train_qgc

    short = cfg.with_overrides(max_steps=2)
    train_idgc(short, tmp_path / "idgc", progress=False)
    s = train_qgc(short, tmp_path / "qgc", tmp_path / "idgc", progress=False)
    assert s["finished"] and (tmp_path / "qgc" / "qgc_pairs.pt").is_file()
    train_idgc(short, tmp_path / "idgc1", progress=False, stop_after=1)  # another IDGC: other weights
    with pytest.raises(TrainError, match="trained on pairs of another IDGC"):
        train_qgc(cfg, tmp_path / "qgc", tmp_path / "idgc1", resume=True, progress=False)
