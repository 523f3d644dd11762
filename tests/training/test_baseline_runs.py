"""Baselines through the one code path: `[idgc] kind` in the config, train all, export, Generator, QGC plug-in."""

from __future__ import annotations

import json

import pytest
import torch

from dexgys.training.config import from_dict, load_train_config
from dexgys.training.errors import TrainConfigError
from dexgys.training.toy import write_toy_dataset

ENC = dict(hand="shadow", object_encoder="light_qgc", text_dim=32, text_max_tokens=16, hand_points=64)
TINY = dict(width=32, depth=1, heads=2, dim_head=16)
TABLES = {
    "graspcvae": dict(ENC, latent=8, encoder_sizes=[32], decoder_sizes=[64]),
    "grasptta": dict(
        ENC, latent=8, encoder_sizes=[32], decoder_sizes=[64], contact_points=64, contact_width=16, tta_steps=2
    ),
    "scenediffuser": dict(ENC, **TINY, steps=10),
    "dgtr": dict(ENC, **TINY, queries=3, static_fraction=0.5, pen_fraction=0.5),
}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    pytest.importorskip("dexgys.models.text")
    return write_toy_dataset(tmp_path_factory.mktemp("base") / "data", records_per_object=2)


def _cfg(data, kind: str, refiner: str = "none", steps: int = 2):
    d = load_train_config("toy").with_overrides(root=data, max_steps=steps).to_dict()
    d["idgc"]["kind"], d["idgc"]["model"] = kind, dict(TABLES[kind])
    d["qgc"]["kind"] = refiner
    return from_dict(d, source=f"<{kind}>")


def test_config_kinds_are_checked(data) -> None:
    d = load_train_config("toy").to_dict()
    d["idgc"]["kind"] = "graspvae"
    with pytest.raises(TrainConfigError, match="idgc.kind.*unknown model kind 'graspvae'"):
        from_dict(d)
    d["idgc"]["kind"] = "none"
    with pytest.raises(TrainConfigError, match="idgc.kind"):
        from_dict(d)
    d["idgc"]["kind"] = "graspcvae"  # the toy's IDGC table is not a GraspCVAE's
    with pytest.raises(
        TrainConfigError, match=r"unknown key `idgc.model.width` = 32; \[idgc.model\] knows: cmap_reduction"
    ):
        from_dict(d)
    cfg = _cfg(data, "graspcvae")
    assert from_dict(cfg.to_dict()) == cfg and cfg.to_dict()["idgc"]["kind"] == "graspcvae"
    assert "kind" not in load_train_config("toy").to_dict()["idgc"]  # IDGC configs read as before


def test_shipped_baseline_configs_load() -> None:
    for name, kind, refiner in (
        ("graspcvae_cpu", "graspcvae", "none"),
        ("graspcvae_nopen_qgc_cpu", "graspcvae", "qgc"),
        ("grasptta_cpu", "grasptta", "none"),
        ("scenediffuser_nopen_cpu", "scenediffuser", "none"),
        ("dgtr_cpu", "dgtr", "none"),
        ("idgc_pen100_cpu", "", "none"),
        ("idgc_tta_cpu", "idgc_tta", "none"),
        ("dgtr_paper", "dgtr", "none"),
    ):
        cfg = load_train_config(name)
        assert (cfg.idgc.kind, cfg.qgc.kind or "qgc") == (kind, refiner), name
    assert load_train_config("graspcvae_nopen_cpu").idgc.model["w_obj_pen"] == 0.0
    assert load_train_config("graspcvae_nopen_cpu").idgc.model["latent"] == 64  # merged over its base's table


@pytest.mark.parametrize("kind", sorted(TABLES))
def test_baseline_trains_exports_and_generates(kind, data, tmp_path) -> None:
    from dexgys.inference.generator import Generator
    from dexgys.models.checkpoint import export_model
    from dexgys.training.run import train_all

    s = train_all(_cfg(data, kind), tmp_path / "run", progress=False)
    assert s["finished"] and s["qgc"] is None and not (tmp_path / "run" / "qgc").exists()
    doc = export_model(tmp_path / "run", tmp_path / "model")
    assert doc["idgc"]["kind"] == kind and doc["qgc"] is None
    gen = Generator.from_pretrained(tmp_path / "model")
    assert type(gen.idgc).__name__.lower().startswith(kind[:4]) and gen.kind == kind
    res = gen.generate("mug", "To use the mug, hold its handle.", n=2, refine=False, n_points=64)
    assert res.poses.shape == (2, 6 + gen.hand.dof) and torch.isfinite(res.poses).all()
    again = Generator.from_run(tmp_path / "run").generate(
        "mug", "To use the mug, hold its handle.", n=2, refine=False, n_points=64
    )
    assert torch.allclose(res.poses, again.poses, atol=1e-5)
    if kind == "dgtr":
        meta = json.loads((tmp_path / "model" / "model.json").read_text())["idgc"]["config"]
        assert meta["groups"] > 0 and meta["static_after"] == 1 and meta["pen_after"] == 1


def test_qgc_plugs_into_a_baseline(data, tmp_path) -> None:
    from dexgys.inference.generator import Generator
    from dexgys.models.checkpoint import export_model
    from dexgys.training.run import train_all

    s = train_all(_cfg(data, "graspcvae", refiner="qgc"), tmp_path / "run", progress=False)
    assert s["finished"] and s["qgc"]["finished"] and (tmp_path / "run" / "qgc_pairs.pt").is_file()
    export_model(tmp_path / "run", tmp_path / "model")
    gen = Generator.from_pretrained(tmp_path / "model")
    assert gen.kind == "graspcvae" and gen.qgc is not None
    res = gen.generate("mug", "To use the mug, hold its handle.", n=2, n_points=64)
    assert res.poses.shape == res.coarse.shape == (2, 6 + gen.hand.dof)


def test_evaluate_model_scores_a_baseline_without_qgc(data, tmp_path) -> None:
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, format_table
    from dexgys.inference.generator import Generator
    from dexgys.models.checkpoint import export_model
    from dexgys.training.run import train_all

    train_all(_cfg(data, "graspcvae"), tmp_path / "run", progress=False)
    export_model(tmp_path / "run", tmp_path / "model")
    gen = Generator.from_pretrained(tmp_path / "model")
    cfg = EvalConfig(n=2, simulate=False, features=False, max_queries=2, swap=True, swap_queries=1)
    out = evaluate_model(gen, data, "test", cfg=cfg)
    assert set(out["stages"]) == {"idgc"} and out["model_kind"] == "graspcvae"
    table = format_table(out)
    assert "| GraspCVAE |" in table and "QGC vs" not in table


def test_report_paper_evaluates_what_is_there_and_reuses_scores(data, tmp_path, monkeypatch) -> None:
    from dexgys.inference.evaluate import EvalConfig
    from dexgys.models.checkpoint import export_model
    from dexgys.report import paper as report
    from dexgys.training.run import train_all

    train_all(_cfg(data, "graspcvae", refiner="qgc"), tmp_path / "run", progress=False)
    export_model(tmp_path / "run", tmp_path / "runs" / "graspcvae_nopen_qgc")  # a model folder
    (tmp_path / "runs" / "graspcvae").symlink_to(tmp_path / "run")  # a run folder
    cfg = EvalConfig(n=2, simulate=False, features=False, max_queries=2, swap=False)
    res = report.paper_report(data, tmp_path / "runs", tmp_path / "out", cfg)
    assert res["evaluated"] == ["graspcvae", "graspcvae_nopen_qgc"] and "dgtr" in res["missing"]
    text = (tmp_path / "out" / "tables.md").read_text()
    assert "## Table 5: QGC as a plug-in" in text and "| + QGC | " in text
    assert "| DGTR (not run) |" in text and "`--config dgtr_cpu`" in text
    assert "(3.14)" in text  # the paper's GraspCVAE CD beside ours
    assert "| graspcvae | `graspcvae_cpu` |" in text and report.training_seconds(tmp_path / "runs" / "graspcvae") > 0
    # a second report reuses the finished score files: nothing is evaluated again
    monkeypatch.setattr("dexgys.inference.evaluate.evaluate_model", lambda *a, **k: pytest.fail("evaluated again"))
    again = report.paper_report(data, tmp_path / "runs", tmp_path / "out", cfg)
    assert again["evaluated"] == res["evaluated"]


def test_idgc_tta_trains_its_contactnet_on_a_trained_idgc(data, tmp_path) -> None:
    from dexgys.training.run import load_stage_model, pick_checkpoint, train_all

    d = load_train_config("toy").with_overrides(root=data, max_steps=2).to_dict()
    d["qgc"]["kind"] = "none"
    train_all(from_dict(d), tmp_path / "idgc", progress=False)  # a trained IDGC
    d["idgc"]["kind"] = "idgc_tta"
    d["idgc"]["model"] = {
        **d["idgc"]["model"],
        "contact_points": 64,
        "contact_width": 16,
        "tta_steps": 2,
        "w_base": 0.0,
    }
    with pytest.raises(TrainConfigError, match="w_base = 0.*--init"):
        train_all(from_dict(d), tmp_path / "bare", progress=False)
    d["idgc"]["init"] = str(tmp_path / "idgc")
    s = train_all(from_dict(d), tmp_path / "tta", progress=False)
    assert s["finished"]
    idgc, _ = load_stage_model(pick_checkpoint(tmp_path / "idgc" / "idgc", "last"))
    tta, ck = load_stage_model(pick_checkpoint(tmp_path / "tta" / "idgc", "last"))
    assert ck["meta"]["init"]["into"] == "base"
    base, trained = idgc.state_dict(), tta.base.state_dict()
    assert all(torch.equal(base[k], trained[k]) for k in base)  # the IDGC is left as it was
