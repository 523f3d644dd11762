"""`dexgys view` and `dexgys replay`: bad inputs refused before work (exit 2, one line, nothing written)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from tests.sim.conftest import load_references

from dexgys.cli.main import main


@pytest.fixture(scope="module")
def shapes(tmp_path_factory) -> Path:
    from dexgys.objects.io import write_dataset
    from dexgys.sim.reference import reference_objects

    root = tmp_path_factory.mktemp("shapes")
    write_dataset([reference_objects()["R_cylinder"]], root)
    return root


@pytest.fixture
def grasps(tmp_path: Path) -> Path:
    recs = [r for r in load_references("shadow") if r["obj_id"] == "R_cylinder"][:2]
    recs.append(dict(recs[0], obj_id="P404"))
    path = tmp_path / "g.json"
    path.write_text(json.dumps(recs))
    return path


def _refused(argv: list[str], match: str, folder: Path, capsys) -> None:
    before = sorted(p.name for p in folder.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and len(err.splitlines()) == 1 and "Traceback" not in err
    assert re.search(match, err), err
    assert sorted(p.name for p in folder.iterdir()) == before


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--html", "OUT/v.txt"], r"expected a \.html or \.htm file"),
        (["--html", "GRASPS"], "is the grasps file this command reads"),
        (["--index", "9", "--html", "OUT/v.html"], r"--index 9: .* holds 3 record"),
        (["--object-id", "nope", "--html", "OUT/v.html"], "--object-id nope: no usable record"),
        (["--index", "2", "--html", "OUT/v.html"], r"object 'P404' is not there"),
        (["--eval", "GRASPS", "--html", "OUT/v.html"], "is not an evaluate-grasps result"),
        (["--hand", "allegro", "--html", "OUT/v.html"], "none of the 3 records .* for hand 'allegro'"),
    ],
)
def test_view_refuses_bad_inputs(extra, match, grasps: Path, shapes: Path, tmp_path: Path, capsys) -> None:
    extra = [str(grasps) if a == "GRASPS" else a.replace("OUT", str(tmp_path)) for a in extra]
    _refused(["view", str(grasps), "--objects", str(shapes), *extra], match, tmp_path, capsys)


def test_view_refuses_a_busy_port(grasps: Path, shapes: Path, tmp_path: Path, capsys) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        _refused(
            ["view", str(grasps), "--objects", str(shapes), "--port", str(port)],
            "cannot listen there",
            tmp_path,
            capsys,
        )


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--index", "0", "--out", "OUT/r.avi"], r"expected a \.gif or \.mp4 file"),
        (["--index", "0", "--out", "GRASPS"], r"expected a \.gif|is the grasps file"),
        (["--index", "5", "--out", "OUT/r.gif"], r"--index 5: .* holds 3 record"),
        (["--index", "2", "--out", "OUT/r.gif"], "object 'P404' is not there"),
        (["--index", "0", "--out", "OUT/r.gif", "--protocol", "fc"], "'fc' is not one of"),
        (["--index", "0", "--out", "OUT/r.gif", "--hand", "human"], "the simulated tests are of robot hands"),
        (["--out", "OUT/r.gif"], "Missing option '--index'"),
    ],
)
def test_replay_refuses_bad_inputs(extra, match, grasps: Path, shapes: Path, tmp_path: Path, capsys) -> None:
    extra = [str(grasps) if a == "GRASPS" else a.replace("OUT", str(tmp_path)) for a in extra]
    _refused(["replay", str(grasps), "--objects", str(shapes), *extra], match, tmp_path, capsys)


def test_replay_writes_a_gif(grasps: Path, shapes: Path, tmp_path: Path, capsys) -> None:
    from PIL import Image

    out = tmp_path / "r.gif"
    assert (
        main(
            [
                "replay",
                str(grasps),
                "--index",
                "0",
                "--objects",
                str(shapes),
                "--out",
                str(out),
                "--decomposition",
                "hull",
                "--frames",
                "10",
                "--width",
                "96",
                "--height",
                "72",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "dgb-fc: SUCCESS" in text and "push +z" in text
    assert Image.open(out).n_frames >= 10
