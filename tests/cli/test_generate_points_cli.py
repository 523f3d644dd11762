"""`dexgys generate --points`: grasps of a single-view cloud; the options that need a mesh are refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dexgys.cli.main import main
from dexgys.objects import make_object
from dexgys.objects.views import single_view_points

TEXT = "Hold the mug by its handle."


@pytest.fixture(scope="module")
def cloud(tmp_path_factory) -> Path:
    mug = make_object("mug", 0)
    cam = mug.mesh.bounds.mean(0) + np.array([0.4, -0.3, 0.3])
    path = tmp_path_factory.mktemp("cloud") / "mug_view.npy"
    np.save(path, single_view_points(mug, cam, 1024, seed=0))
    return path


def test_generate_from_a_single_view(cloud: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "g.json"
    assert (
        main(["generate", "--points", str(cloud), "--text", TEXT, "-n", "2", "--out", str(out), "--category", "mug"])
        == 0
    )
    recs = json.loads(out.read_text())
    assert len(recs) == 2 and recs[0]["obj_id"] == "mug_view" and recs[0]["cate_id"] == "mug"
    assert len(recs[0]["dex_grasp"]) == 28
    assert not (tmp_path / "g_objects").exists()  # no mesh, no object folder
    assert "1024 points" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--settle"], "--settle need the object's surface"),
        (["--relax"], "--relax need the object's surface"),
        (["--object", "mug"], "give --object .* or --points .*, one of them"),
        (["--scale", "0.001"], "applies to a mesh file"),
    ],
)
def test_mesh_options_are_refused(cloud: Path, tmp_path: Path, capsys, extra, match) -> None:
    import re

    out = tmp_path / "g.json"
    assert main(["generate", "--points", str(cloud), "--text", TEXT, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    assert not out.exists()


def test_a_cloud_in_millimetres_is_refused(tmp_path: Path, cloud: Path, capsys) -> None:
    mm = tmp_path / "mm.npy"
    np.save(mm, np.load(cloud) * 1000.0)
    assert main(["generate", "--points", str(mm), "--text", TEXT, "--out", str(tmp_path / "g.json")]) == 2
    assert "is the file in millimetres" in capsys.readouterr().err
