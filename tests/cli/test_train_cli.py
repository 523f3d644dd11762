"""`dexgys train`, `dexgys export`, `dexgys generate` -> `dexgys evaluate-grasps`, through the real entry point."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dexgys.cli.main import main
from dexgys.data.records import read_records
from dexgys.training.trainer import latest_checkpoint, load_checkpoint

TEXT = "To use the mug, pinch its handle with the thumb and index finger."
SHORT = "Pinch the mug's handle with the thumb."  # within the toy model's 16 tokens


@pytest.fixture(scope="module")
def toy_data(tmp_path_factory):
    from dexgys.training.toy import write_toy_dataset

    return write_toy_dataset(tmp_path_factory.mktemp("cli") / "data", records_per_object=2)


def test_bad_config_and_missing_model(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "bad.toml"
    bad.write_text("[idgc.optim]\nlr = -1\n")
    assert main(["train", "idgc", "--data", str(tmp_path), "--config", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert f"error: {bad}: key `idgc.optim.lr` = -1.0: must be > 0" in capsys.readouterr().err
    from dexgys.inference import generator

    monkeypatch.setattr(generator, "PRETRAINED_DIR", tmp_path / "absent")
    assert main(["generate", "--object", "mug", "--text", TEXT, "--out", str(tmp_path / "g.json")]) == 2
    assert "no pretrained model is shipped yet" in capsys.readouterr().err


def test_train_resume_guard(toy_data, tmp_path, capsys):
    pytest.importorskip("dexgys.models.text")
    run = tmp_path / "run"
    args = ["train", "idgc", "--data", str(toy_data), "--config", "toy", "--out", str(run), "--no-progress"]
    assert main(args + ["--max-steps", "2"]) == 0
    assert "idgc: finished at step 2 of 2" in capsys.readouterr().out
    assert main(args + ["--max-steps", "2"]) == 2
    assert "is not empty; pass --resume" in capsys.readouterr().err
    assert main(args + ["--max-steps", "3", "--resume"]) == 0  # a longer schedule: continues from step 2
    assert "finished at step 3 of 3" in capsys.readouterr().out
    with open(run / "metrics.csv", newline="") as f:
        assert [r["step"] for r in csv.DictReader(f)] == ["1", "2", "3"]
    other = tmp_path / "other.toml"
    other.write_text("[data]\nn_points = 32\n")
    assert main(args + ["--resume", "--config", str(other)]) == 2
    assert "config differs from the run's" in capsys.readouterr().err


@pytest.mark.slow
def test_train_export_generate_evaluate(toy_data, tmp_path, capsys):
    pytest.importorskip("dexgys.models.text")
    run, model = tmp_path / "run", tmp_path / "model"
    assert (
        main(
            [
                "train",
                "all",
                "--data",
                str(toy_data),
                "--config",
                "toy",
                "--out",
                str(run),
                "--no-progress",
                "--max-steps",
                "2",
            ]
        )
        == 0
    )
    assert (run / "qgc_pairs.pt").is_file() and (run / "summary.json").is_file()
    assert main(["export", str(run), "--out", str(model)]) == 0
    assert "IDGC + QGC, float32" in capsys.readouterr().out
    tuned = tmp_path / "tuned"  # fine-tuning from the exported folder: both stages start from its weights
    assert (
        main(
            [
                "train",
                "all",
                "--data",
                str(toy_data),
                "--config",
                "toy",
                "--out",
                str(tuned),
                "--no-progress",
                "--max-steps",
                "1",
                "--init",
                str(model),
            ]
        )
        == 0
    )
    for stage in ("idgc", "qgc"):
        meta = load_checkpoint(latest_checkpoint(tuned / stage))["meta"]
        assert meta["init"]["from"] == f"{model.resolve()} ({stage}, float32)"
    capsys.readouterr()
    scores = tmp_path / "scores.json"
    assert (
        main(
            [
                "evaluate-model",
                "--data",
                str(toy_data),
                "--model",
                str(model),
                "-n",
                "2",
                "--max-queries",
                "1",
                "--protocol",
                "dexgys-fc",
                "--protocol",
                "dexgys-gravity6",
                "--out",
                str(scores),
                "--no-progress",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    printed = captured.out
    assert "queries:" not in captured.err and "simulations:" not in captured.err
    assert "$ dexgys evaluate-model --data" in printed and "| IDGC + QGC |" in printed
    assert "--protocol dexgys-fc --protocol dexgys-gravity6" in printed  # the command line as given, repeated option
    assert "Success (dexgys-fc)" in printed and "Success (dexgys-gravity6)" in printed
    for bad, message in (("bogus", "'bogus' is not KEY=VALUE"), ("x=1", "unknown settling setting 'x'")):
        assert (
            main(
                [
                    "evaluate-model",
                    "--data",
                    str(toy_data),
                    "--model",
                    str(model),
                    "-n",
                    "2",
                    "--max-queries",
                    "1",
                    "--no-sim",
                    "--no-progress",
                    "--settle-set",
                    bad,
                ]
            )
            == 2
        )
        assert message in capsys.readouterr().err
    doc = json.loads(scores.read_text())
    row = doc["stages"]["idgc+qgc"]
    assert (
        doc["grasps"] == 2
        and 0.0 <= row["success_dexgys-gravity6"] <= 1.0
        and row["success"] == row["success_dexgys-fc"]
    )
    partial = tmp_path / (scores.name + ".partial.jsonl")
    assert not partial.exists()  # the finished queries are kept only until the scores are written
    partial.write_text('{"stages": {}}\n')
    assert (
        main(
            [
                "evaluate-model",
                "--data",
                str(toy_data),
                "--model",
                str(model),
                "-n",
                "2",
                "--max-queries",
                "1",
                "--no-sim",
                "--out",
                str(scores),
                "--no-progress",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "continuing from" in err and "not a query log of `dexgys evaluate-model`" in err
    assert json.loads(scores.read_text()) == doc  # nothing half-written over the earlier scores
    out = tmp_path / "grasps.json"
    assert (
        main(
            [
                "generate",
                "--object",
                "mug",
                "--text",
                TEXT,
                "-n",
                "2",
                "--out",
                str(out),
                "--model",
                str(model),
                "--seed",
                "3",
            ]
        )
        == 2
    )  # the toy model reads 16 tokens: a longer sentence is refused, not cut
    assert "this model reads at most 16" in capsys.readouterr().err and not out.exists()
    assert (
        main(
            [
                "generate",
                "--object",
                "mug",
                "--text",
                SHORT,
                "-n",
                "2",
                "--out",
                str(out),
                "--model",
                str(model),
                "--render",
                str(tmp_path / "grasps.png"),
                "--seed",
                "3",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    for name, extra in (
        ("coarse.json", ["--no-refine"]),
        ("step0.json", ["--refine-step", "0"]),
        ("eta0.json", ["--no-refine", "--eta", "0"]),
        ("eta1.json", ["--no-refine", "--eta", "1"]),
    ):
        assert (
            main(
                [
                    "generate",
                    "--object",
                    "mug",
                    "--text",
                    SHORT,
                    "-n",
                    "2",
                    "--out",
                    str(tmp_path / name),
                    "--model",
                    str(model),
                    "--seed",
                    "3",
                    *extra,
                ]
            )
            == 0
        )
    coarse, step0, eta0, eta1 = (
        read_records(tmp_path / name, dof=22) for name in ("coarse.json", "step0.json", "eta0.json", "eta1.json")
    )
    assert np.allclose([r.dex_grasp for r in step0], [r.dex_grasp for r in coarse], atol=1e-5)
    assert not np.allclose([r.dex_grasp for r in eta1], [r.dex_grasp for r in eta0], atol=1e-5)
    assert main(["generate", "--object", "mug", "--text", SHORT, "--out", str(tmp_path / "x.json"), "--eta", "2"]) == 2
    assert "--eta" in capsys.readouterr().err
    assert (
        main(["generate", "--object", "mug", "--text", SHORT, "--out", str(tmp_path / "x.json"), "--refine-step", "-1"])
        == 2
    )
    capsys.readouterr()
    recs = read_records(out, dof=22)
    assert len(recs) == 2 and recs[0].cate_id == "mug" and recs[0].guidance == SHORT
    assert (
        main(
            [
                "generate",
                "--object",
                "mug",
                "--text",
                SHORT,
                "-n",
                "2",
                "--out",
                str(tmp_path / "settled.json"),
                "--model",
                str(model),
                "--seed",
                "3",
                "--settle",
            ]
        )
        == 0
    )
    settled = read_records(tmp_path / "settled.json", dof=22)
    assert len(settled) == 2 and not np.allclose([r.dex_grasp for r in settled], [r.dex_grasp for r in recs])
    # Two of three settled candidates; without --settle there is no energy to rank them by (a usage error).
    assert (
        main(
            [
                "generate",
                "--object",
                "mug",
                "--text",
                SHORT,
                "-n",
                "2",
                "--out",
                str(tmp_path / "picked.json"),
                "--model",
                str(model),
                "--seed",
                "3",
                "--settle",
                "--candidates",
                "3",
            ]
        )
        == 0
    )
    assert len(read_records(tmp_path / "picked.json", dof=22)) == 2
    capsys.readouterr()
    assert (
        main(
            [
                "generate",
                "--object",
                "mug",
                "--text",
                SHORT,
                "-n",
                "2",
                "--out",
                str(tmp_path / "x.json"),
                "--model",
                str(model),
                "--candidates",
                "3",
            ]
        )
        != 0
    )
    assert "they need settle on" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()
    objects = tmp_path / "grasps_objects"
    assert (objects / "metaV2" / "object_id.json").is_file() and f"--objects {objects}" in printed
    assert (tmp_path / "grasps.png").stat().st_size > 1000
    assert (
        main(
            [
                "evaluate-grasps",
                str(out),
                "--hand",
                "shadow",
                "--objects",
                str(objects),
                "--workers",
                "1",
                "--decomposition",
                "hull",
            ]
        )
        == 0
    )
    rows = json.loads(out.with_suffix(".eval.json").read_text())
    # The pair works: every grasp was simulated (whatever the untrained model's grasps achieve).
    assert len(rows) == 2
    assert all(r["failure_reason"] not in ("invalid_record", "missing_object", "object_error", "error") for r in rows)
