"""`dexgys generate` on a real-style mesh, then `dexgys evaluate-grasps` on its output (issue 28): the object's size
and repair are printed, the stages say what runs, the picture has its views, and the exit codes tell a batch
with invalid inputs (3) from a clean one (0)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh
from PIL import Image

from dexgys.cli.main import main
from dexgys.data.records import read_records

TEXT = "To use the mug, hold its body with the whole hand."


def _open_can(path):  # type: ignore[no-untyped-def]
    c = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=32)
    trimesh.Trimesh(c.vertices, c.faces[np.abs(c.face_normals[:, 2]) < 0.5], process=False).export(path)
    return path


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """One generate run on an open can, settled and rendered from two cameras: (folder, code, stdout, stderr)."""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    root = tmp_path_factory.mktemp("gen")
    can = _open_can(root / "can.stl")
    o, e = io.StringIO(), io.StringIO()
    with redirect_stdout(o), redirect_stderr(e):
        code = main(
            [
                "generate",
                "--object",
                str(can),
                "--text",
                TEXT,
                "-n",
                "1",
                "--out",
                str(root / "grasps.json"),
                "--category",
                "mug",
                "--settle",
                "--render",
                str(root / "grasps.png"),
                "--render-views",
                "top,bottom",
                "--render-size",
                "64",
            ]
        )
    return root, code, o.getvalue(), e.getvalue()


def test_generate_reports_the_object_and_its_stages(generated):
    root, code, out, err = generated
    assert code == 0, err
    assert "object can (mug): 7.0 x 7.0 x 10.0 cm (x y z, z up), diagonal 14.1 cm, 124 faces" in err
    assert "repair: filled 2 holes in 1 open piece" in err
    assert "sampling 1 grasp (ddim), then refining them (QGC), then settling them onto the surface (about 1 s" in err
    assert "wrote 1 grasps to" in out and "2 view(s): top, bottom" in out
    recs = read_records(root / "grasps.json", dof=22)
    assert len(recs) == 1 and recs[0].cate_id == "mug" and recs[0].obj_id == "can"
    img = np.asarray(Image.open(root / "grasps.png"))
    assert img.shape[:2] == (64, 128)  # one grasp, two views side by side
    top, bottom = img[:, :64].astype(float), img[:, 64:].astype(float)
    assert np.abs(top - bottom).mean() > 1.0  # two cameras, two pictures
    written = root / "grasps_objects" / "OakInkObjectsV2" / "can" / "align_ds" / "can.obj"
    closed = trimesh.load(written, process=False)
    assert closed.is_watertight  # the repaired (closed) object is what the grasps were made for


def test_evaluate_generated_says_what_it_runs(generated, monkeypatch, capsys):
    root, code, _, _ = generated
    assert code == 0
    monkeypatch.setenv("XDG_CACHE_HOME", str(root / "cache"))  # a new mesh: CoACD must run (and say so)
    grasps = root / "grasps.json"
    res = root / "eval.json"
    assert (
        main(
            [
                "evaluate-grasps",
                str(grasps),
                "--objects",
                str(root / "grasps_objects"),
                "--workers",
                "1",
                "--protocol",
                "dexgys-gravity6",
                "--no-metrics",
                "--out",
                str(res),
            ]
        )
        == 0
    )
    cap = capsys.readouterr()
    assert "decomposing 1 new object into convex pieces (CoACD" in cap.err
    assert "object can (mug)" in cap.err and "repair: none needed" in cap.err
    assert "(any of six directions)" in cap.out and "all six directions" in cap.out
    assert "invalid inputs" not in cap.out
    # The same run again finds the pieces cached: no decomposition line.
    assert (
        main(
            [
                "evaluate-grasps",
                str(grasps),
                "--objects",
                str(root / "grasps_objects"),
                "--workers",
                "1",
                "--protocol",
                "dexgys-gravity6",
                "--no-metrics",
                "--out",
                str(res),
            ]
        )
        == 0
    )
    assert "decomposing" not in capsys.readouterr().err


def test_a_batch_with_invalid_inputs_exits_3(generated, capsys):
    root, code, _, _ = generated
    assert code == 0
    good = json.loads((root / "grasps.json").read_text())[0]
    mixed = root / "mixed.json"
    mixed.write_text(json.dumps([good, dict(good, dex_grasp=good["dex_grasp"][:27]), dict(good, obj_id="gone")]))
    res = root / "mixed.eval.json"
    assert (
        main(
            [
                "evaluate-grasps",
                str(mixed),
                "--objects",
                str(root / "grasps_objects"),
                "--workers",
                "1",
                "--decomposition",
                "hull",
                "--no-metrics",
                "--out",
                str(res),
            ]
        )
        == 3
    )
    cap = capsys.readouterr()
    assert re.search(r"invalid inputs +2 \(not simulated", cap.out), cap.out
    last = cap.err.strip().splitlines()[-1]
    assert last.startswith("error: 2 of 3 records were invalid and not processed (first: ")
    assert "record 1: field `dex_grasp` has 27 numbers" in last and "record 2: object 'gone' is not in" in last
    rows = json.loads(res.read_text())
    assert [r["failure_reason"] for r in rows][1:] == ["invalid_record", "missing_object"]


def test_generate_refuses_to_overwrite_its_mesh(tmp_path, capsys):
    can = _open_can(tmp_path / "can.obj")
    before = can.read_bytes()
    assert main(["generate", "--object", str(can), "--text", TEXT, "--out", str(can)]) == 2
    assert "is the object mesh this command reads" in capsys.readouterr().err
    assert can.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["can.obj"]


def test_evaluate_with_another_repair_hands_the_objects_over(generated, capsys):
    """--repair hull: the workers get the objects as checked (the hull), not as they would load them by default."""
    root, code, _, _ = generated
    assert code == 0
    res = root / "hull.eval.json"
    assert (
        main(
            [
                "evaluate-grasps",
                str(root / "grasps.json"),
                "--objects",
                str(root / "grasps_objects"),
                "--workers",
                "1",
                "--repair",
                "hull",
                "--decomposition",
                "hull",
                "--no-metrics",
                "--out",
                str(res),
            ]
        )
        == 0
    )
    assert "repair: replaced by its convex hull" in capsys.readouterr().err
    assert [r["failure_reason"] for r in json.loads(res.read_text())] != ["object_error"]
