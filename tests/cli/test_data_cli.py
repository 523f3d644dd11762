import json

import numpy as np
import torch
from PIL import Image

from dexgys.cli.main import main
from dexgys.data.dataset import record_key
from dexgys.data.records import validate_record
from dexgys.hands import load_hand


def test_data_stats(tmp_path, capsys):
    hand = load_hand("shadow")
    g = torch.Generator().manual_seed(0)
    recs, extras = [], {}
    for i, (cat, act) in enumerate([("mug", "0001"), ("mug", "0002"), ("knife", "0004")]):
        r = {
            "cate_id": cat,
            "obj_id": f"{cat}_{i:04d}",
            "action_id": act,
            "guidance": f"To use a {cat}, hold the handle with your thumb and index finger.",
            "dex_grasp": hand.random_pose(1, generator=g)[0].tolist(),
        }
        recs.append(r)
        extras[record_key(validate_record(r))] = {
            "hand": "shadow",
            "metrics": {"success": i != 1, "max_penetration": 0.002, "q1": 0.05},
        }
    (tmp_path / "train.json").write_text(json.dumps(recs[:2]))
    (tmp_path / "test.json").write_text(json.dumps(recs[2:]))
    (tmp_path / "train_extras.json").write_text(json.dumps({k: v for k, v in list(extras.items())[:2]}))
    assert main(["data", "stats", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "3 records, 3 objects" in out and "train 2, test 1" in out
    assert "shadow 2" in out and "unknown 1" in out
    assert "success 50.0%" in out and "mean max penetration 0.200 cm" in out
    img = np.asarray(Image.open(tmp_path / "stats.png"))
    assert img.shape[0] > 100 and img.std() > 10


def test_data_stats_bad_folder(tmp_path, capsys):
    assert main(["data", "stats", str(tmp_path)]) == 2
    assert "no train/test record files" in capsys.readouterr().err


def test_data_objects_regenerates_a_builds_shape_folder(tmp_path, capsys):
    """`dexgys data objects` writes the build's objects, the same bytes every time (datasets ship as JSON)."""
    for name in ("a", "b"):
        assert main(["data", "objects", "--preset", "tiny", "--categories", "mug", "--out", str(tmp_path / name)]) == 0
    assert "2 objects" in capsys.readouterr().out
    files = {p.relative_to(tmp_path / "a"): p.read_bytes() for p in sorted((tmp_path / "a").rglob("*")) if p.is_file()}
    again = {p.relative_to(tmp_path / "b"): p.read_bytes() for p in sorted((tmp_path / "b").rglob("*")) if p.is_file()}
    assert files == again and any(p.suffix == ".obj" for p in files)
    ids = json.loads((tmp_path / "a" / "metaV2" / "object_id.json").read_text())
    assert len(ids) == 2 and all(i.startswith("P") for i in ids)
    assert main(["data", "objects", "--preset", "tiny", "--categories", "spaceship", "--out", str(tmp_path / "c")]) == 2
    assert "unknown categories" in capsys.readouterr().err
