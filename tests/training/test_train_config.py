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


@pytest.mark.parametrize(
    "text,match",
    [
        ("[optim]\nlr = 1", r"unknown key `optim` = .*sections: data, run, idgc, qgc, pairs"),
        ("[idgc.optim]\nlrr = 1e-3", r"unknown key `idgc.optim.lrr` = 0.001; \[idgc.optim\] knows: lr, lr_min"),
        ("[idgc.optim]\nlr = -1e-3", r"key `idgc.optim.lr` = -0.001: must be > 0"),
        ("[idgc.optim]\nbatch_size = 1.5", r"key `idgc.optim.batch_size` = 1.5: expected an integer"),
        ("[idgc.optim]\nlr = 1e-4\nlr_min = 1e-3", r"`idgc.optim.lr_min` = 0.001: must not exceed `idgc.optim.lr`"),
        ("[qgc.optim]\nepochs = 0", r"`qgc.optim.epochs` = 0: set epochs >= 1 or max_steps >= 1"),
        ("[data]\nval_fraction = 1.0", r"`data.val_fraction` = 1.0: must be in \[0, 1\)"),
        ('[run]\ndevice = "gpu"', r"`run.device` = 'gpu': must be auto, cpu, cuda"),
        ("[run]\ntensorboard = 1", r"`run.tensorboard` = 1: expected true or false"),
        ('[pairs]\nsampler = "euler"', r"`pairs.sampler` = 'euler': must be 'ddpm' or 'ddim'"),
        ('[pairs]\nmatch = "nearest"', r"`pairs.match` = 'nearest': must be 'pose' or 'chamfer'"),
        ("[idgc]\nmodell = {}", r"unknown key `idgc.modell`"),
        ("data = 3", r"key `data` = 3: expected a table"),
        ('[data]\nhand = "allegro"\n[idgc.model]\nhand = "shadow"', r"`idgc.model.hand` = 'shadow': differs"),
        ("[data\n", r"not valid TOML"),
        # `extends`: a bad value, a missing base, a cycle, and the merged result still checked
        ("extends = 3\n", r"key `extends` = 3: expected a preset name"),
        ('extends = "nope.toml"\n', r"nope.toml: no such config file \(from `extends` in .*bad.toml\)"),
        ('extends = "bad.toml"\n', r"`extends` goes round in a circle: .*bad.toml -> .*bad.toml"),
        ('extends = "cpu_default"\nbogus = 1\n', r"unknown key `bogus`"),
    ],
)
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


def test_extends_lays_a_variant_over_its_base(tmp_path):
    base = load_train_config("cpu_default")
    p = tmp_path / "variant.toml"
    p.write_text('extends = "cpu_default"\n[run]\nval_every = 7\n[qgc.optim]\nlr = 1e-5\nlr_min = 1e-6\n')
    cfg = load_train_config(p)
    assert cfg.source == str(p)
    assert cfg.run.val_every == 7 and cfg.run.log_every == base.run.log_every  # a table merges key by key
    assert (cfg.qgc.optim.lr, cfg.qgc.optim.max_steps) == (1e-5, base.qgc.optim.max_steps)
    assert cfg.idgc == base.idgc and cfg.qgc.model == base.qgc.model and cfg.data == base.data
    # A path is read from the extending file's folder; a chain of them works.
    (tmp_path / "sub").mkdir()
    q = tmp_path / "sub" / "more.toml"
    q.write_text('extends = "../variant.toml"\n[run]\nseed = 3\n')
    more = load_train_config(q)
    assert (more.run.seed, more.run.val_every, more.qgc.optim.lr) == (3, 7, 1e-5)


def test_finetune_preset_is_cpu_default_with_its_own_schedule():
    # --init loads the shipped weights: the networks must be cpu_default's, only the optimisation differs.
    ft, base = load_train_config("cpu_finetune"), load_train_config("cpu_default")
    assert ft.idgc.model == base.idgc.model and ft.qgc.model == base.qgc.model and ft.pairs == base.pairs
    assert ft.data == base.data
    for stage in ("idgc", "qgc"):
        o = getattr(ft, stage).optim
        assert (o.lr, o.lr_min, o.max_steps, o.warmup_steps) == (1e-4, 1e-5, 1500, 50)
    assert (ft.run.checkpoint_every, ft.run.val_every) == (250, 250)
