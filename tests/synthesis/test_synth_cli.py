"""`dexgys synth human` and `dexgys retarget` end to end on a one-object folder."""

from __future__ import annotations

import json

from dexgys.cli.main import main


def test_synth_then_retarget(tmp_path):
    objs = tmp_path / "objs"
    assert main(["objects", "make", "--categories", "trigger_sprayer", "--per-category", "1", "--out", str(objs)]) == 0
    human = tmp_path / "human.json"
    args = ["synth", "human", "--objects", str(objs), "--grasps-per-object", "2", "--out", str(human), "--seed", "1"]
    assert main(args) == 0
    doc = json.loads(human.read_text())
    assert doc["done"] == ["P040000"] and len(doc["grasps"]) >= 1
    before = human.read_text()
    assert main(args) == 0  # resumable: a finished object is not redone
    assert human.read_text() == before
    robot = tmp_path / "robot.json"
    assert main(["retarget", str(human), "--hand", "allegro", "--objects", str(objs), "--out", str(robot)]) == 0
    recs = json.loads(robot.read_text())
    assert len(recs) == len(doc["grasps"])
    r = recs[0]
    assert set(r) >= {"dex_grasp", "obj_id", "cate_id", "action_id", "hand", "contacts"}
    assert (
        len(r["dex_grasp"]) == 22
        and r["hand"] == "allegro"
        and set(r["contacts"]) == {"thumb", "index", "middle", "ring"}
    )


def test_retarget_reports_bad_input(tmp_path, capsys):
    bad = tmp_path / "h.json"
    bad.write_text(json.dumps([{"obj_id": "P040000"}]))
    assert main(["retarget", str(bad), "--hand", "leap", "--out", str(tmp_path / "r.json")]) != 0
    assert "missing field 'cate_id'" in capsys.readouterr().err


def test_synth_workers_give_the_same_file(tmp_path):
    objs = tmp_path / "objs"
    assert (
        main(["objects", "make", "--categories", "mug,trigger_sprayer", "--per-category", "1", "--out", str(objs)]) == 0
    )
    common = ["synth", "human", "--objects", str(objs), "--grasps-per-object", "2", "--iterations", "40"]
    one, two = tmp_path / "one.json", tmp_path / "two.json"
    assert main(common + ["--out", str(one)]) == 0
    assert main(common + ["--out", str(two), "--workers", "2"]) == 0
    doc = json.loads(one.read_text())
    assert len(doc["done"]) == 2 and doc["grasps"]
    assert one.read_text() == two.read_text()


def test_synth_reports_a_broken_object_file(tmp_path, capsys):
    objs = tmp_path / "objs"
    assert main(["objects", "make", "--categories", "mug", "--per-category", "1", "--out", str(objs)]) == 0
    mesh = next(objs.glob("OakInkObjectsV2/*/align_ds/*.obj"))
    mesh.write_text("v 0 0 0\nf 1 2 3\n")
    out = tmp_path / "h.json"
    assert main(["synth", "human", "--objects", str(objs), "--grasps-per-object", "1", "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and mesh.name in err
