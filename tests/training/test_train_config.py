"""Training configs: presets load, values are checked, errors name the file, the key and the value."""

from __future__ import annotations

import pytest

from dexgys.training.config import (
    RESUME_FREE_KEYS,
    from_dict,
    load_train_config,
    preset_names,
    preset_path,
)
from dexgys.training.errors import TrainConfigError


def test_presets_load():
    assert {"paper", "cpu_small"} <= set(preset_names())
    paper = load_train_config("paper")
    o = paper.idgc.optim
    assert (o.lr, o.lr_min, o.weight_decay, o.batch_size, o.epochs) == (2e-4, 2e-5, 5e-6, 64, 100)
    assert paper.qgc.optim.epochs == 20 and paper.data.n_points == 4096
    assert paper.idgc.model["object_encoder"] == "official_object"
    small = load_train_config("cpu_small")
    assert small.idgc.optim.max_steps > 0 and small.idgc.model["width"] < paper.idgc.model["width"]
    assert small.source == str(preset_path("cpu_small"))
    assert load_train_config(preset_path("paper")) == paper  # by file path too
    default = load_train_config("cpu_default")  # cpu_small's networks, more steps for more data
    assert default.idgc.model == small.idgc.model
    # QGC also sees the hand-object offsets (beyond the release); otherwise cpu_small's network.
    assert default.qgc.model == {**small.qgc.model, "hand_features": "object_offset"}
    assert default.idgc.optim.max_steps > small.idgc.optim.max_steps


def test_round_trip_and_overrides():
    cfg = load_train_config("cpu_small")
    assert from_dict(cfg.to_dict()) == cfg
    o = cfg.with_overrides(root="/data", device="cpu", max_steps=7)
    assert o.data.root == "/data" and o.run.device == "cpu"
    assert o.idgc.optim.max_steps == 7 and o.qgc.optim.max_steps == 7
    assert set(cfg.differences(o)) == {"data.root", "run.device", "idgc.optim.max_steps", "qgc.optim.max_steps"}
    assert cfg.differences(o, ignore=RESUME_FREE_KEYS) == []
    assert o.data.objects_dir().as_posix() == "/data/objects"
    o.idgc.model_dict()["width"] = 1  # a copy: the frozen config is unchanged
    assert o.idgc.model["width"] == cfg.idgc.model["width"]


@pytest.mark.parametrize("text,match", [
    ("[optim]\nlr = 1", r"unknown key `optim` = .*sections: data, run, idgc, qgc, pairs"),
    ("[idgc.optim]\nlrr = 1e-3", r"unknown key `idgc.optim.lrr` = 0.001; \[idgc.optim\] knows: lr, lr_min"),
    ("[idgc.optim]\nlr = -1e-3", r"key `idgc.optim.lr` = -0.001: must be > 0"),
    ("[idgc.optim]\nbatch_size = 1.5", r"key `idgc.optim.batch_size` = 1.5: expected an integer"),
    ("[idgc.optim]\nlr = 1e-4\nlr_min = 1e-3", r"`idgc.optim.lr_min` = 0.001: must not exceed `idgc.optim.lr`"),
    ("[qgc.optim]\nepochs = 0", r"`qgc.optim.epochs` = 0: set epochs >= 1 or max_steps >= 1"),
    ("[data]\nval_fraction = 1.0", r"`data.val_fraction` = 1.0: must be in \[0, 1\)"),
    ("[run]\ndevice = \"gpu\"", r"`run.device` = 'gpu': must be auto, cpu, cuda"),
    ("[run]\ntensorboard = 1", r"`run.tensorboard` = 1: expected true or false"),
    ("[pairs]\nsampler = \"euler\"", r"`pairs.sampler` = 'euler': must be 'ddpm' or 'ddim'"),
    ("[pairs]\nmatch = \"nearest\"", r"`pairs.match` = 'nearest': must be 'pose' or 'chamfer'"),
    ("[idgc]\nmodell = {}", r"unknown key `idgc.modell`"),
    ("data = 3", r"key `data` = 3: expected a table"),
    ("[data]\nhand = \"allegro\"\n[idgc.model]\nhand = \"shadow\"", r"`idgc.model.hand` = 'shadow': differs"),
    ("[data\n", r"not valid TOML"),
])
def test_bad_values_name_file_key_value(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(TrainConfigError, match=match) as exc:
        load_train_config(p)
    assert str(p) in str(exc.value)


def test_unknown_model_key_is_refused(tmp_path):
    pytest.importorskip("dexgys.models.idgc")
    p = tmp_path / "bad.toml"
    p.write_text("[idgc.model]\nwidht = 64\n")
    with pytest.raises(TrainConfigError, match=r"unknown key `idgc.model.widht` = 64"):
        load_train_config(p)


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(TrainConfigError, match="no such config file, and not a preset .*cpu_small"):
        load_train_config(tmp_path / "nope.toml")
    with pytest.raises(TrainConfigError, match="not a preset"):
        load_train_config("gpu_huge")
