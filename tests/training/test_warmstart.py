"""Fine-tuning: a stage starts from a model folder, a run folder or a checkpoint of the same network."""

from __future__ import annotations

import pytest
import torch

from dexgys.training.config import load_train_config
from dexgys.training.errors import TrainConfigError
from dexgys.training.toy import write_toy_dataset
from dexgys.training.trainer import latest_checkpoint, load_checkpoint


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    pytest.importorskip("dexgys.models.text")
    from dexgys.training.run import train_idgc

    base = tmp_path_factory.mktemp("warm")
    data = write_toy_dataset(base / "data", records_per_object=2)
    cfg = load_train_config("toy").with_overrides(root=data, max_steps=2)
    train_idgc(cfg, base / "run" / "idgc", progress=False)
    return cfg, base


def _initial(cfg, stage="idgc"):
    from dexgys.training.run import _build

    return _build(cfg, stage, torch.device("cpu"))


@pytest.mark.parametrize("where", ["run", "trainer", "checkpoint", "model"])
def test_init_loads_the_source_weights(trained, where, tmp_path):
    from dexgys.models.checkpoint import export_model

    cfg, base = trained
    src = load_checkpoint(latest_checkpoint(base / "run" / "idgc"))["model"]
    path = {
        "run": base / "run",
        "trainer": base / "run" / "idgc",
        "checkpoint": latest_checkpoint(base / "run" / "idgc"),
    }.get(where)
    if where == "model":
        export_model(base / "run", tmp_path / "model", dtype="float32")
        path = tmp_path / "model"
    fresh, none = _initial(cfg)
    model, meta = _initial(cfg.with_overrides(init=path))
    assert none == {} and meta["init"]["from"].startswith(str(path))
    state = model.state_dict()
    assert all(torch.equal(state[k], v) for k, v in src.items())
    assert any(not torch.equal(fresh.state_dict()[k], v) for k, v in src.items())


def test_init_of_another_network_is_refused(trained):
    cfg, base = trained
    d = cfg.with_overrides(init=base / "run").to_dict()
    d["idgc"]["model"]["depth"] = d["idgc"]["model"].get("depth", 1) + 1
    from dexgys.training.config import from_dict

    with pytest.raises(TrainConfigError, match=r"idgc.init.*another network \(depth: "):
        _initial(from_dict(d))
    with pytest.raises(TrainConfigError, match="no such file or folder"):
        _initial(cfg.with_overrides(init=base / "missing"))


def test_init_is_part_of_the_config(trained):
    from dexgys.training.config import from_dict

    cfg, base = trained
    warm = cfg.with_overrides(init=base / "run")
    assert from_dict(warm.to_dict()).idgc.init == str(base / "run")
    assert warm.differences(cfg) == ["idgc.init", "qgc.init"]
    d = cfg.to_dict()
    d["idgc"]["init"] = 3
    with pytest.raises(TrainConfigError, match="key `idgc.init` = 3: expected a string"):
        from_dict(d)
