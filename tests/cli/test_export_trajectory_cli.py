"""`dexgys export-trajectory`: the file's layout, and every bad input refused before work (exit 2, nothing written)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tests.sim.conftest import load_references

from dexgys.cli.main import main


@pytest.fixture
def grasps(tmp_path: Path) -> Path:
    recs = [r for r in load_references("shadow") if r["obj_id"] == "R_cylinder"][:2]
    path = tmp_path / "g.json"
    path.write_text(json.dumps(recs))
    return path


def test_export_writes_robot_names_and_waypoints(grasps: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "t.json"
    assert main(["export-trajectory", str(grasps), "--object-pose", "0.4,0,0.9", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "dexgys-trajectory/1" and doc["hand"] == "shadow"
    assert doc["units"]["angle"] == "rad" and doc["robot"]["wrist_frame"] == "rh_palm"
    assert "rh_A_FFJ0" in doc["robot"]["actuator_names"] and "rh_FFJ1" in doc["robot"]["joint_names"]
    assert [g["index"] for g in doc["grasps"]] == [0, 1] and doc["skipped"] == []
    assert [p["phase"] for p in doc["grasps"][0]["points"]] == ["approach", "reach", "pregrasp", "grasp", "squeeze"]
    assert doc["grasps"][0]["obj_id"] == "R_cylinder"
    assert "wrote 2 trajectories" in capsys.readouterr().out


def test_some_records_unusable_exit_3(grasps: Path, tmp_path: Path) -> None:
    recs = json.loads(grasps.read_text())
    bad = tmp_path / "b.json"
    bad.write_text(json.dumps([recs[0], dict(recs[0], dex_grasp=[0.0] * 5)]))
    out = tmp_path / "t.json"
    assert main(["export-trajectory", str(bad), "--object-pose", "0,0,0", "--out", str(out)]) == 3
    doc = json.loads(out.read_text())
    assert len(doc["grasps"]) == 1 and doc["skipped"][0]["index"] == 1 and "dex_grasp" in doc["skipped"][0]["reason"]


@pytest.mark.parametrize(
    "args, match",
    [
        (["--object-pose", "1,2"], "--object-pose '1,2': 2 numbers"),
        (["--object-pose", "0,0,0,1,1,0,0"], "norm 1.414"),
        (["--object-pose", "0,0,0", "--hand", "human"], "--hand human: a human hand is not a robot"),
        (["--object-pose", "0,0,0", "--hand", "nohand"], "unknown hand 'nohand'"),
        (["--object-pose", "0,0,0", "--index", "7"], "--index 7: .* holds 2 record"),
        (["--object-pose", "0,0,0", "--hand", "leap"], "none of the 2 records .* for hand 'leap'"),
        (["--object-pose", "0,0,0", "--close-time", "0"], "--close-time"),
        (["--object-pose", "0,0,0", "--out", "x.txt"], "expected a .json file"),
    ],
)
def test_bad_inputs_exit_2_before_work(grasps: Path, tmp_path: Path, capsys, args, match) -> None:
    args = [a if a != "x.txt" else str(tmp_path / "x.txt") for a in args]
    out = tmp_path / "t.json"
    full = ["export-trajectory", str(grasps), *args] + ([] if "--out" in args else ["--out", str(out)])
    assert main(full) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and len(err.splitlines()) == 1
    import re

    assert re.search(match, err), err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]


def test_output_may_not_overwrite_the_grasps(grasps: Path, capsys) -> None:
    before = grasps.read_bytes()
    assert main(["export-trajectory", str(grasps), "--object-pose", "0,0,0", "--out", str(grasps)]) == 2
    assert "is the grasps file this command reads" in capsys.readouterr().err
    assert grasps.read_bytes() == before
