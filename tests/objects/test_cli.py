import json

import numpy as np
from click.testing import CliRunner
from PIL import Image

from dexgys.cli.objects import objects


def test_make_and_show(tmp_path):
    runner = CliRunner()
    out = tmp_path / "shapes"
    r = runner.invoke(
        objects, ["make", "--categories", "mug,knife", "--per-category", "2", "--seed", "4", "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "metaV2" / "object_id.json").read_text())
    assert {v["name"] for v in meta.values()} == {"mug_0004", "mug_0005", "knife_0004", "knife_0005"}
    assert (out / "OakInkObjectsV2" / "mug_0004" / "align_ds" / "mug_0004_parts.json").is_file()
    png = tmp_path / "mug.png"
    r = runner.invoke(
        objects, ["show", "mug_0004", "--root", str(out), "--out", str(png), "--width", "160", "--height", "120"]
    )
    assert r.exit_code == 0, r.output
    img = np.asarray(Image.open(png))
    assert img.shape[:2] == (120, 160) and img.reshape(-1, img.shape[-1]).std(0).max() > 5
    r = runner.invoke(objects, ["make", "--categories", "spoon", "--out", str(out)])
    assert r.exit_code != 0 and "unknown categories" in r.output
