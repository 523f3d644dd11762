"""``dexgys evaluate-grasps``: per-record results in input order, bad records reported, summary printed."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from tests.sim.conftest import load_references

from dexgys.cli.main import main


@pytest.fixture(scope="module")
def objects_dir(tmp_path_factory, ref_objects) -> Path:
    from dexgys.objects.io import write_dataset

    root = tmp_path_factory.mktemp("shapes")
    write_dataset([ref_objects["R_cylinder"]], root)
    return root


def _records(kinds: list[str]) -> list[dict]:
    refs = {r["kind"]: r for r in load_references("shadow") if r["obj_id"] == "R_cylinder"}
    return [refs[k] for k in kinds]


def test_evaluate_grasps_end_to_end(tmp_path: Path, objects_dir: Path, capsys) -> None:
    recs = _records(["wrap", "far"])
    corrupt = dict(recs[0], dex_grasp=[0.0] * 5)
    missing = dict(recs[0], obj_id="P999999")
    grasps = tmp_path / "g.json"
    grasps.write_text(json.dumps([recs[0], corrupt, recs[1], missing, "junk"]))
    out = tmp_path / "res.json"
    code = main(
        [
            "evaluate-grasps",
            str(grasps),
            "--hand",
            "shadow",
            "--objects",
            str(objects_dir),
            "--out",
            str(out),
            "--workers",
            "1",
        ]
    )
    assert code == 3  # the batch completed, but three of its inputs were invalid (issue 28's exit codes)
    rows = json.loads(out.read_text())
    assert [r["index"] for r in rows] == [0, 1, 2, 3, 4]
    assert [r["success"] for r in rows] == [True, False, False, False, False]
    assert [r["failure_reason"] for r in rows] == [
        None,
        "invalid_record",
        "no_contact",
        "missing_object",
        "invalid_record",
    ]
    assert "record 1" in rows[1]["detail"] and "dex_grasp" in rows[1]["detail"]
    assert rows[0]["q1"] > 0.05 and 0 <= rows[0]["max_penetration"] < 0.005
    text = capsys.readouterr().out
    assert "success rate" in text and "20.00 %" in text and "mean max penetration" in text and " cm" in text


def test_no_metrics_says_not_computed(tmp_path: Path, objects_dir: Path, capsys) -> None:
    grasps = tmp_path / "g.json"
    grasps.write_text(json.dumps(_records(["wrap"])))
    out = tmp_path / "res.json"
    assert (
        main(
            [
                "evaluate-grasps",
                str(grasps),
                "--objects",
                str(objects_dir),
                "--workers",
                "1",
                "--no-metrics",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    row = json.loads(out.read_text())[0]
    assert row["success"] and row["q1"] is None and row["max_penetration"] is None
    # Q1 and penetration were skipped: no made-up 0 or nan in their place.
    assert "100.00 %" in text and "nan" not in text
    assert [line.split()[-2:] for line in text.splitlines() if line.startswith("mean")] == [["not", "computed"]] * 2


def test_unreadable_file_is_one_clear_error(tmp_path: Path, objects_dir: Path, capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    code = main(["evaluate-grasps", str(bad), "--objects", str(objects_dir)])
    assert code != 0
    assert "not valid JSON" in capsys.readouterr().err


@pytest.mark.slow
def test_many_grasps(tmp_path: Path, objects_dir: Path, capsys) -> None:
    """Acceptance size: DEXGYS_EVAL_GRASPS=200 (default 24), jittered references, all cores."""
    n = int(os.environ.get("DEXGYS_EVAL_GRASPS", "24"))
    base = _records(["wrap", "far", "fingertip"])
    rng = np.random.default_rng(0)
    recs = []
    for i in range(n):
        r = dict(base[i % 3])
        g = np.array(r["dex_grasp"])
        g[6:] += rng.normal(0, 0.02, len(g) - 6)
        r["dex_grasp"] = g.tolist()
        recs.append(r)
    grasps = tmp_path / "many.json"
    grasps.write_text(json.dumps(recs))
    assert main(["evaluate-grasps", str(grasps), "--objects", str(objects_dir)]) == 0
    rows = json.loads(grasps.with_suffix(".eval.json").read_text())
    assert len(rows) == n and all({"success", "q1", "max_penetration", "failure_reason"} <= set(r) for r in rows)
    assert "success rate" in capsys.readouterr().out


def test_settle_tests_the_settled_grasp(tmp_path: Path, objects_dir: Path, ref_objects) -> None:
    """--settle: each row's pose is SettleStep's output for the record (its seed too), and the verdict is that pose's."""
    import pickle

    from dexgys.hands import load_hand
    from dexgys.inference.contact import SettleStep
    from dexgys.sim.config import load_sim_config
    from dexgys.sim.protocol import GraspSimulator

    rec = _records(["fingertip"])[0]
    grasps = tmp_path / "g.json"
    grasps.write_text(json.dumps([rec]))
    out = tmp_path / "res.json"
    assert (
        main(
            [
                "evaluate-grasps",
                str(grasps),
                "--objects",
                str(objects_dir),
                "--workers",
                "1",
                "--no-metrics",
                "--settle",
                "--settle-set",
                "iterations=20",
                "--settle-seed",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    row = json.loads(out.read_text())[0]
    assert row["input_pose"] == rec["dex_grasp"]
    hand, obj = load_hand("shadow"), ref_objects["R_cylinder"]
    step = pickle.loads(pickle.dumps(SettleStep((("iterations", "20"),), seed=1)))  # it travels to workers
    want = step(hand, obj, np.asarray([rec["dex_grasp"]]))[0]
    # Float32 settling in another process: the same pose to a few micro-units (7e-6 rad seen), not bit for bit.
    np.testing.assert_allclose(row["pose"], want, atol=5e-5)
    seed0 = SettleStep((("iterations", "20"),))(hand, obj, np.asarray([rec["dex_grasp"]]))[0]
    assert np.abs(seed0 - want).max() > 1e-3  # the seed reached the settling
    assert np.abs(want - np.asarray(rec["dex_grasp"])).max() > 1e-4  # settling moved it
    sim = GraspSimulator(hand, obj, load_sim_config())
    assert row["success"] == sim.run(np.asarray(row["pose"]), "dexgys-fc").success


def test_settle_set_names_a_bad_setting(tmp_path: Path, objects_dir: Path, capsys) -> None:
    grasps = tmp_path / "g.json"
    grasps.write_text(json.dumps(_records(["wrap"])))
    code = main(["evaluate-grasps", str(grasps), "--objects", str(objects_dir), "--settle-set", "iteratoins=5"])
    assert code == 2
    assert "iteratoins" in capsys.readouterr().err
