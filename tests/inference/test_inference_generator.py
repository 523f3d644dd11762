"""Generator on a tiny model trained for a few steps and exported: shapes, names, seeds, inputs, records."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dexgys.data.records import validate_record
from dexgys.hands import load_hand
from dexgys.objects import make_object
from dexgys.objects.meshfile import obj_bytes

TEXT = "To use the mug, pinch its handle with the thumb and index finger."


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    pytest.importorskip("dexgys.models.text")
    from dexgys.models.checkpoint import export_model
    from dexgys.training.config import load_train_config
    from dexgys.training.run import train_all
    from dexgys.training.toy import write_toy_dataset

    tmp = tmp_path_factory.mktemp("gen")
    data = write_toy_dataset(tmp / "data", records_per_object=2)
    cfg = load_train_config("toy").with_overrides(root=data, max_steps=2)
    summary = train_all(cfg, tmp / "run", progress=False)
    assert summary["finished"]
    doc = export_model(tmp / "run", tmp / "model")
    return tmp, doc


@pytest.fixture(scope="module")
def gen(trained):
    from dexgys.inference import Generator

    return Generator.from_pretrained(trained[0] / "model")


def test_export_folder(trained):
    tmp, doc = trained
    meta = json.loads((tmp / "model" / "model.json").read_text())
    assert meta == doc and meta["dtype"] == "float32" and meta["hand"] == "shadow"
    assert meta["idgc"]["weights"] == "idgc.safetensors" and meta["qgc"]["weights"] == "qgc.safetensors"
    assert meta["codec"]["rotation"] == meta["idgc"]["config"]["rotation"]
    size = sum((tmp / "model" / f).stat().st_size for f in ("idgc.safetensors", "qgc.safetensors"))
    assert size < 50e6 and meta["weights_bytes"] <= size
    from safetensors.torch import load_file

    keys = load_file(str(tmp / "model" / "idgc.safetensors")).keys()
    assert not any("encoder.layer." in k for k in keys)  # the frozen text backbone is not stored
    assert meta["refine_step"] == 1.0


def test_exported_refine_step_is_the_default(trained, gen, tmp_path):
    """`export --refine-step` sets what generate() uses when not told; an explicit step still wins."""
    from dexgys.inference import Generator
    from dexgys.models.checkpoint import export_model
    from dexgys.training.errors import ExportError

    doc = export_model(trained[0] / "run", tmp_path / "m", refine_step=0.5)
    half = Generator.from_pretrained(tmp_path / "m")
    assert doc["refine_step"] == 0.5 and half.refine_step == 0.5 and gen.refine_step == 1.0
    res = half.generate("mug", TEXT, n=2, seed=1)
    assert res.extra["refine_step"] == 0.5
    assert torch.allclose(res.poses, gen.generate("mug", TEXT, n=2, seed=1, refine_step=0.5).poses, atol=1e-6)
    assert torch.allclose(
        half.generate("mug", TEXT, n=2, seed=1, refine_step=1.0).poses,
        gen.generate("mug", TEXT, n=2, seed=1).poses,
        atol=1e-6,
    )
    again = export_model(trained[0] / "run", tmp_path / "m2", refine_step=0.5)
    for f in ("model.json", "idgc.safetensors", "qgc.safetensors"):  # the same export, byte for byte
        assert (tmp_path / "m" / f).read_bytes() == (tmp_path / "m2" / f).read_bytes(), f
    assert again == doc
    with pytest.raises(ExportError, match="refine_step must be a finite number >= 0, got -1"):
        export_model(trained[0] / "run", tmp_path / "bad", refine_step=-1)


def test_portable_paths(tmp_path):
    from dexgys.models.checkpoint import portable_path

    assert portable_path(tmp_path / "data" / "set", base=tmp_path) == "data/set"
    assert portable_path("/elsewhere/data", base=tmp_path) == "/elsewhere/data"  # outside: kept as given
    assert portable_path("", base=tmp_path) == ""


def test_shapes_names_and_seeds(gen):
    res = gen.generate("mug", TEXT, n=3, seed=1)
    hand = load_hand("shadow")
    assert res.poses.shape == (3, 28) and res.coarse.shape == (3, 28) and res.poses.dtype == torch.float32
    assert res.hand_points.shape == (3, 1024, 3)
    assert list(res.joint_values[0]) == hand.joint_names and len(res.joint_values) == 3
    assert res.joint_values[2][hand.joint_names[4]] == pytest.approx(float(res.poses[2, 10]))
    assert not torch.equal(res.poses, res.coarse)  # QGC moved them (its output layer trained for 2 steps)
    again = gen.generate("mug", TEXT, n=3, seed=1)
    assert torch.equal(again.poses, res.poses) and torch.equal(again.coarse, res.coarse)
    other = gen.generate("mug", TEXT, n=3, seed=2)
    assert not torch.equal(other.coarse, res.coarse)
    coarse_only = gen.generate("mug", TEXT, n=3, seed=1, refine=False)
    assert torch.equal(coarse_only.poses, coarse_only.coarse) and torch.equal(coarse_only.coarse, res.coarse)
    assert res.extra["refine_step"] == 1.0 and coarse_only.extra["refine_step"] is None
    unrefined = gen.generate("mug", TEXT, n=3, seed=1, refine_step=0.0)  # a zero step leaves IDGC's grasps
    assert torch.allclose(unrefined.poses, res.coarse, atol=1e-5) and torch.equal(unrefined.coarse, res.coarse)


def test_ddim_eta(gen):
    default = gen.generate("mug", TEXT, n=3, seed=1, refine=False)
    assert default.extra["eta"] == gen.sampler_defaults["eta"] == 1.0  # model.json "sampler"
    base = gen.generate("mug", TEXT, n=3, seed=1, refine=False, eta=0.0)
    assert torch.equal(gen.generate("mug", TEXT, n=3, seed=1, refine=False, eta=0.0).poses, base.poses)
    noisy = gen.generate("mug", TEXT, n=3, seed=1, refine=False, eta=1.0)
    assert noisy.extra["eta"] == 1.0 and not torch.equal(noisy.poses, base.poses)
    assert torch.equal(noisy.poses, default.poses)
    assert torch.equal(gen.generate("mug", TEXT, n=3, seed=1, refine=False, eta=1.0).poses, noisy.poses)
    ddpm = gen.generate("mug", TEXT, n=1, seed=1, refine=False, sampler="ddpm", eta=1.0)
    assert ddpm.extra["eta"] is None  # DDPM has no eta
    assert ddpm.extra["steps"] == gen.idgc.diffusion.steps and default.extra["steps"] >= 1  # the steps that ran
    from dexgys.inference import InferenceError

    for bad in (-0.1, 1.5, float("nan"), "1", True):
        with pytest.raises(InferenceError, match="eta must be a number in"):
            gen.generate("mug", TEXT, n=1, eta=bad)


def test_object_inputs(gen, tmp_path):
    asset = make_object("mug", 4)
    by_asset = gen.generate(asset, TEXT, n=2, seed=4)
    by_name = gen.generate("mug", TEXT, n=2, seed=4)  # make_object("mug", seed)
    assert torch.equal(by_asset.poses, by_name.poses) and by_name.object.obj_id == asset.obj_id
    mesh = tmp_path / "cup.obj"
    mesh.write_bytes(obj_bytes(asset.mesh.vertices * 1000.0, asset.mesh.faces))  # millimetres
    by_file = gen.generate(mesh, TEXT, n=2, seed=4, scale=0.001)
    assert by_file.object.obj_id == "cup" and by_file.poses.shape == (2, 28)
    assert by_file.object.bbox_diagonal == pytest.approx(asset.bbox_diagonal, rel=1e-6)
    pts = np.asarray(asset.sample_points(500, 0)[0])
    shift = np.array([0.1, -0.2, 0.3])
    a = gen.generate(pts, TEXT, n=2, seed=0, refine=False)
    b = gen.generate(pts + shift, TEXT, n=2, seed=0, refine=False)
    # Clouds are bbox-centred for the networks; grasps come back in the caller's frame.
    assert torch.allclose(b.poses[:, :3], a.poses[:, :3] + torch.tensor(shift, dtype=torch.float32), atol=1e-4)
    assert torch.allclose(b.poses[:, 3:], a.poses[:, 3:], atol=1e-4)
    two = gen.generate("mug", [TEXT, "To hold the mug, wrap the hand around its body."], n=2)
    assert two.poses.shape == (4, 28) and two.guidance[1] == TEXT and two.guidance[2].startswith("To hold")


def test_records_validate(gen):
    from dexgys.inference import InferenceError

    res = gen.generate("mug", TEXT, n=2, seed=0)
    recs = res.to_records(action_id="0001")
    assert len(recs) == 2 and recs[0]["obj_id"] == res.object.obj_id and recs[0]["cate_id"] == "mug"
    for i, r in enumerate(recs):
        validate_record(r, i, dof=22)
    bare = gen.generate(np.asarray(make_object("mug", 0).sample_points(200, 0)[0]), TEXT, n=1)
    with pytest.raises(InferenceError, match="pass cate_id and obj_id"):
        bare.to_records()
    assert bare.to_records(cate_id="mug", obj_id="m1", action_id="0002")[0]["action_id"] == "0002"


def test_bad_inputs(gen):
    from dexgys.inference import InferenceError

    with pytest.raises(InferenceError, match="neither a mesh file, a category"):
        gen.generate("spaceship", TEXT)
    with pytest.raises(InferenceError, match="non-empty sentence"):
        gen.generate("mug", "  ")
    with pytest.raises(InferenceError, match=r"\[N, 3\]"):
        gen.generate(np.zeros((10, 2)), TEXT)
    for bad in (-0.5, float("nan"), "1"):
        with pytest.raises(InferenceError, match="refine_step must be a finite number >= 0"):
            gen.generate("mug", TEXT, refine_step=bad)


def test_from_run_matches_export(trained, gen):
    from dexgys.inference import Generator

    run = Generator.from_run(trained[0] / "run")
    a = run.generate("mug", TEXT, n=2, seed=3)
    b = gen.generate("mug", TEXT, n=2, seed=3)
    assert torch.allclose(a.poses, b.poses, atol=1e-6)  # float32 export: the same weights


def test_no_shipped_model_is_explained(monkeypatch, tmp_path):
    from dexgys.inference import Generator, InferenceError, generator

    monkeypatch.setattr(generator, "PRETRAINED_DIR", tmp_path / "absent")
    with pytest.raises(InferenceError, match="no pretrained model is shipped yet .*dexgys train all.*dexgys export"):
        Generator.from_pretrained()


def test_lazy_top_level_name():
    import dexgys
    from dexgys.inference import Generator

    assert dexgys.Generator is Generator


def test_evaluate_model_rows(trained, gen):
    from dexgys.data.dataset import DexGYSDataset
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, format_table, queries

    data = trained[0] / "data"
    ds = DexGYSDataset(data, "test", objects=data / "objects")
    qs = queries(ds)
    # One query per distinct sentence of a target group, every record in exactly one group.
    assert len({(ds.records[i].obj_id, ds.records[i].action_id, t) for i, t, _ in qs}) == len(qs)
    assert sorted(i for g in ds.target_groups().values() for i in g) == list(range(len(ds)))
    res = evaluate_model(
        gen, data, "test", objects=data / "objects", cfg=EvalConfig(n=3, max_queries=2, simulate=False)
    )
    assert res["queries"] == 2 and res["grasps"] == 6
    for stage in ("idgc", "idgc+qgc"):
        row = res["stages"][stage]
        assert row["cd_cm2"] > 0 and row["pen_cm"] >= 0 and 0 <= row["con"] <= 1
        assert row["div_rotation_deg"] > 0  # three different samples
    table = format_table(res)
    assert "| IDGC + QGC |" in table and "2 queries x 3 grasps" in table
    # The run records what the model's defaults resolved to (its config keeps None for them).
    own = gen.sampler_defaults
    want_eta = float(own.get("eta", 0.0)) if own.get("sampler") == "ddim" else 0.0
    assert res["config"]["eta"] is None and res["sampling"]["eta"] == want_eta
    want_steps = own.get("steps") if own.get("sampler") == "ddim" else None
    assert res["sampling"]["sampler"] == "ddim" and res["sampling"]["steps"] == (want_steps or 10)
    assert f"(test split, DDIM-{res['sampling']['steps']} eta {want_eta:g})" in table
    old = {k: v for k, v in res.items() if k != "sampling"}  # a score file from before the record
    assert "2 queries x 3 grasps (test split)" in format_table(old)


def test_evaluate_model_settled_row(trained, gen):
    """--settle adds a third row; the first two are those of the same run without it."""
    from dexgys.inference import InferenceError
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, format_table

    data = trained[0] / "data"
    kw = dict(n=2, max_queries=1, simulate=False)
    plain = evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(**kw))
    res = evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(settle=True, **kw))
    assert list(res["stages"]) == ["idgc", "idgc+qgc", "idgc+qgc+settle"]
    assert list(plain["stages"]) == ["idgc", "idgc+qgc"]
    for stage in plain["stages"]:
        assert res["stages"][stage] == plain["stages"][stage]
    # (The toy model's grasps are far from the object: settling, which acts on contacts within 2 cm, may leave
    # them as they are; the rows are computed alike.)
    assert set(res["stages"]["idgc+qgc+settle"]) == set(res["stages"]["idgc+qgc"])
    table = format_table(res)
    assert "| IDGC + QGC + settling |" in table and "settling vs QGC: penetration" in table
    # No iterations: the settled grasps are the refined ones.
    still = evaluate_model(
        gen,
        data,
        "test",
        objects=data / "objects",
        cfg=EvalConfig(settle=True, settle_overrides={"iterations": "0"}, **kw),
    )
    assert still["stages"]["idgc+qgc+settle"] == still["stages"]["idgc+qgc"]
    with pytest.raises(InferenceError, match="settle_overrides are given but settle is off"):
        evaluate_model(
            gen, data, "test", objects=data / "objects", cfg=EvalConfig(settle_overrides={"iterations": "0"}, **kw)
        )
    with pytest.raises(InferenceError, match="unknown settling setting 'x'"):
        evaluate_model(
            gen, data, "test", objects=data / "objects", cfg=EvalConfig(settle=True, settle_overrides={"x": "1"}, **kw)
        )


def test_relaxed_grasps_and_row(trained, gen):
    """relax: the settled grasps closed on in MuJoCo; a fourth row; each grasp is its input or a relaxation of it."""
    from dexgys.inference import InferenceError
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, format_table

    res = gen.generate("mug", TEXT, n=2, seed=1, settle=True, relax=True, relax_rounds=1)
    assert res.unrelaxed is not None and res.unrelaxed.shape == res.poses.shape
    chosen = res.extra["relax"]["chosen"]
    assert len(chosen) == 2 and set(chosen) <= {0, 1}
    for j, c in enumerate(chosen):
        same = torch.equal(res.poses[j], res.unrelaxed[j])
        assert same == (c == 0)
    settled = gen.generate("mug", TEXT, n=2, seed=1, settle=True)
    assert torch.equal(settled.poses, res.unrelaxed)
    with pytest.raises(InferenceError, match="relax needs the object's mesh"):
        gen.generate(np.random.default_rng(0).normal(size=(256, 3)) * 0.03, TEXT, relax=True)
    for bad in (-1, 1.5, True):
        with pytest.raises(InferenceError, match="relax_rounds must be an integer >= 0"):
            gen.generate("mug", TEXT, relax=True, relax_rounds=bad)
    from dexgys.sim.relax import DEFAULT_ROUNDS

    assert res.extra["relax"]["rounds"] == 1
    assert gen.generate("mug", TEXT, n=1, seed=1, settle=True, relax=True).extra["relax"]["rounds"] == DEFAULT_ROUNDS

    data = trained[0] / "data"
    kw = dict(n=2, max_queries=1, simulate=False)
    out = evaluate_model(
        gen, data, "test", objects=data / "objects", cfg=EvalConfig(settle=True, relax=True, relax_rounds=1, **kw)
    )
    assert list(out["stages"]) == ["idgc", "idgc+qgc", "idgc+qgc+settle", "idgc+qgc+settle+relax"]
    assert out["config"]["relax_rounds"] == 1
    # No rounds given: the scores record the default that was run.
    assert (
        evaluate_model(
            gen, data, "test", objects=data / "objects", cfg=EvalConfig(settle=True, relax=True, **dict(kw, n=1))
        )["config"]["relax_rounds"]
        == DEFAULT_ROUNDS
    )
    assert "| IDGC + QGC + settling + sim relaxation |" in format_table(out)
    with pytest.raises(InferenceError, match="relax scores the settled grasps"):
        evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(relax=True, **kw))


def test_candidates_keep_the_lowest_settling_energy(trained, gen):
    """candidates=K: K grasps drawn and settled per sentence, the n lowest-energy ones kept, lowest first."""
    from dexgys.inference import InferenceError
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, format_table

    texts = [TEXT, "Hold the mug by its body."]
    every = gen.generate("mug", texts, n=3, seed=2, settle=True)
    assert every.settle_energy is not None and every.settle_energy.shape == (6,)
    picked = gen.generate("mug", texts, n=2, seed=2, settle=True, candidates=3)
    assert len(picked) == 4 and picked.extra["candidates"] == 3 and every.extra["candidates"] is None
    for s in range(2):  # per sentence, the two lowest of its three, lowest first
        e = every.settle_energy[3 * s : 3 * s + 3]
        order = torch.argsort(e, stable=True)[:2] + 3 * s
        assert torch.equal(picked.poses[2 * s : 2 * s + 2], every.poses[order])
        assert torch.equal(picked.coarse[2 * s : 2 * s + 2], every.coarse[order])
        assert torch.equal(picked.unsettled[2 * s : 2 * s + 2], every.unsettled[order])
        assert torch.equal(picked.settle_energy[2 * s : 2 * s + 2], e.sort(stable=True).values[:2])
    assert picked.guidance == [TEXT, TEXT, texts[1], texts[1]]
    for bad in (1, 2.5, True):
        with pytest.raises(InferenceError, match=r"candidates must be an integer >= n \(2\)"):
            gen.generate("mug", TEXT, n=2, settle=True, candidates=bad)
    with pytest.raises(InferenceError, match="they need settle on"):
        gen.generate("mug", TEXT, n=2, candidates=3)

    data = trained[0] / "data"
    kw = dict(n=2, max_queries=1, simulate=False)
    res = evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(settle=True, candidates=3, **kw))
    assert list(res["stages"]) == ["idgc", "idgc+qgc", "idgc+qgc+settle", "idgc+qgc+settle+select"]
    assert res["grasps"] == 2 and res["config"]["candidates"] == 3
    table = format_table(res)
    assert "| IDGC + QGC + settling + selection |" in table and "selection (3 candidates) vs settling" in table
    relaxed = evaluate_model(
        gen,
        data,
        "test",
        objects=data / "objects",
        cfg=EvalConfig(settle=True, candidates=3, relax=True, relax_rounds=0, **kw),
    )
    assert list(relaxed["stages"])[-1] == "idgc+qgc+settle+select+relax"
    # No rounds: relaxation keeps the selected grasps (a closing is never kept over its input), so its row is
    # the selection's.
    assert relaxed["stages"]["idgc+qgc+settle+select+relax"] == relaxed["stages"]["idgc+qgc+settle+select"]
    for stage in res["stages"]:
        assert relaxed["stages"][stage] == res["stages"][stage]
    with pytest.raises(InferenceError, match="they need settle on"):
        evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(candidates=3, **kw))
    with pytest.raises(InferenceError, match=r"candidates must be an integer >= n \(2\)"):
        evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(settle=True, candidates=1, **kw))


def test_evaluate_model_counts_why_grasps_fail(trained, gen):
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, format_table

    data = trained[0] / "data"
    res = evaluate_model(
        gen, data, "test", objects=data / "objects", cfg=EvalConfig(n=2, max_queries=1, protocols=("dexgys-gravity6",))
    )
    known = {"penetration", "no_contact", "slip", "unstable", "invalid_pose", "uncoupled"}
    for stage in ("idgc", "idgc+qgc"):
        reasons = res["failures"][stage]["dexgys-gravity6"]
        assert set(reasons) <= known
        assert sum(reasons.values()) == pytest.approx(1.0 - res["stages"][stage]["success_dexgys-gravity6"])
    assert "IDGC + QGC, dexgys-gravity6 failures:" in format_table(res)


def test_evaluate_model_simulates_only_the_chosen_rows(trained, gen):
    """sim_stages: the named rows get success and failures, the others every other score, the same values."""
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, format_table
    from dexgys.inference.generator import InferenceError

    data = trained[0] / "data"
    kw = dict(n=2, max_queries=1, protocols=("dexgys-gravity6",), swap=False, features=False)
    whole = evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(**kw))
    some = evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(sim_stages=("idgc+qgc",), **kw))
    assert "success_dexgys-gravity6" not in some["stages"]["idgc"] and set(some["failures"]) == {"idgc+qgc"}
    assert some["stages"]["idgc+qgc"] == whole["stages"]["idgc+qgc"]
    assert some["stages"]["idgc"]["cd_cm2"] == whole["stages"]["idgc"]["cd_cm2"]
    assert "Success (dexgys-gravity6)" in format_table(some)  # the column stays: one row has it
    with pytest.raises(InferenceError, match="only the rows"):
        evaluate_model(
            gen, data, "test", objects=data / "objects", cfg=EvalConfig(sim_stages=("idgc+qgc+settle",), **kw)
        )
    with pytest.raises(InferenceError, match="sim_stages must be among"):
        evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(sim_stages=("qgc",), **kw))


def test_evaluate_model_on_the_held_out_training_objects(trained, gen):
    """split "heldout": the training file's records of the objects the model was validated on, and only those."""
    from dexgys.data.dataset import DexGYSDataset
    from dexgys.inference import Generator, InferenceError
    from dexgys.inference.evaluate import EvalConfig, evaluate_model, queries

    tmp, data = trained[0], trained[0] / "data"
    held = gen.held_out_objects()
    assert held and Generator.from_run(tmp / "run").held_out_objects() == held
    train = DexGYSDataset(data, "train", objects=data / "objects")
    expected = [q for q in queries(train) if train.records[q[0]].obj_id in held]
    assert 0 < len(expected) < len(queries(train))
    res = evaluate_model(gen, data, "heldout", objects=data / "objects", cfg=EvalConfig(n=2, simulate=False))
    assert res["split"] == "heldout" and res["queries"] == len(expected)
    blind = Generator(gen.idgc, gen.qgc, {k: v for k, v in gen.meta.items() if k != "training"})
    with pytest.raises(InferenceError, match="records no held-out training objects"):
        evaluate_model(blind, data, "heldout", objects=data / "objects", cfg=EvalConfig(n=2, simulate=False))


def test_subsample_is_evenly_spaced_and_ordered():
    from dexgys.inference.evaluate import subsample

    items = list(range(10))
    assert subsample(items, None) == items and subsample(items, 10) == items and subsample(items, 50) == items
    assert subsample(items, 3) == [0, 3, 6] and subsample(items, 5) == [0, 2, 4, 6, 8]
    picked = subsample(list(range(950)), 400)
    assert len(set(picked)) == 400 and picked == sorted(picked) and picked[-1] > 940  # spans the whole list


def test_evaluate_model_rejects_an_unknown_protocol(gen, trained):
    from dexgys.inference.evaluate import EvalConfig, evaluate_model
    from dexgys.inference.generator import InferenceError

    data = trained[0] / "data"
    with pytest.raises(InferenceError, match="'slip'"):
        evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(protocols=("dexgys-fc", "slip")))


def test_nearest_target_is_zero_on_a_target():
    from dexgys.inference.evaluate import _nearest_target
    from dexgys.metrics import hand_chamfer

    hand = load_hand("shadow")
    poses = hand.random_pose(3, generator=torch.Generator().manual_seed(0))
    pts = hand.surface_points(poses, n=256)
    d = _nearest_target(pts[[1, 2]], pts, lambda a, b: hand_chamfer(a, b, reduction="mean"))
    assert torch.allclose(d, torch.zeros(2), atol=1e-8)  # cdist in float32: (3e-5 m)^2
    d0 = _nearest_target(pts[[0]], pts[[1, 2]], lambda a, b: hand_chamfer(a, b, reduction="mean"))
    assert float(d0) > 1e-6


def test_evaluate_model_continues_from_its_checkpoint(trained, gen, tmp_path, monkeypatch):
    """A run stopped after its first query and started again with the same file scores what one run does."""
    from dexgys.inference import InferenceError
    from dexgys.inference.evaluate import EvalConfig, evaluate_model

    data = trained[0] / "data"
    # The swap test generates again after the queries (it is not in the log): off, to count the queries' calls.
    cfg = EvalConfig(n=2, max_queries=2, protocols=("dexgys-gravity6",), swap=False)
    whole = evaluate_model(gen, data, "test", objects=data / "objects", cfg=cfg)
    log = tmp_path / "scores.json.partial.jsonl"

    def stop_after_first(done: int, total: int) -> None:
        if done == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        evaluate_model(gen, data, "test", objects=data / "objects", cfg=cfg, progress=stop_after_first, checkpoint=log)
    assert len(log.read_text().splitlines()) == 2  # the header and the first query
    calls = []
    real = type(gen).generate
    monkeypatch.setattr(type(gen), "generate", lambda self, *a, **kw: calls.append(kw["seed"]) or real(self, *a, **kw))
    resumed = evaluate_model(gen, data, "test", objects=data / "objects", cfg=cfg, checkpoint=log)
    assert calls == [1]  # only the second query was generated
    assert resumed == whole
    assert len(log.read_text().splitlines()) == 3
    # The simulations are not in the log: another worker count or protocol may continue it.
    fc = evaluate_model(
        gen,
        data,
        "test",
        objects=data / "objects",
        checkpoint=log,
        cfg=EvalConfig(n=2, max_queries=2, protocols=("dexgys-fc",), workers=2, swap=False),
    )
    assert calls == [1] and fc["stages"]["idgc"]["cd_cm2"] == whole["stages"]["idgc"]["cd_cm2"]
    with pytest.raises(InferenceError, match=r"written by another run \(it differs in 'config.n'\)"):
        evaluate_model(gen, data, "test", objects=data / "objects", cfg=EvalConfig(n=3, max_queries=2), checkpoint=log)


@pytest.mark.slow
def test_evaluate_model_on_ray_scores_what_a_local_run_does(trained, gen, tmp_path):
    """Queries and simulations as Ray tasks (a local 2-CPU instance): the same scores and the same query log."""
    pytest.importorskip("ray", reason="Ray is the optional `cluster` extra (pip install 'dexgys[cluster]')")
    from dexgys.cluster import RayPool
    from dexgys.inference.evaluate import EvalConfig, evaluate_model

    data = trained[0] / "data"
    cfg = EvalConfig(n=2, max_queries=3, settle=True, swap=False, features=False)
    local = evaluate_model(gen, data, "test", objects=data / "objects", cfg=cfg, checkpoint=tmp_path / "a.jsonl")
    with RayPool(num_cpus=2, threads=torch.get_num_threads()) as pool:
        far = evaluate_model(
            gen, data, "test", objects=data / "objects", cfg=cfg, checkpoint=tmp_path / "b.jsonl", pool=pool
        )
    assert far == local
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()
