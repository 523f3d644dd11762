"""The offline page in a real headless browser (Debian's Chromium): it loads without errors and shows the grasp."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dexgys.cli.main import main
from dexgys.viz.browser import capture, find_chromium

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="no Chromium on this machine (apt-get install chromium, or set "
    "DEXGYS_CHROMIUM); the browser test needs a real browser",
)


def test_page_loads_and_shows_hand_and_object(shapes: Path, grasps_file: Path, eval_file: Path, tmp_path: Path) -> None:
    page = tmp_path / "view.html"
    assert (
        main(
            [
                "view",
                str(grasps_file),
                "--objects",
                str(shapes),
                "--eval",
                str(eval_file),
                "--index",
                "0",
                "--html",
                str(page),
            ]
        )
        == 0
    )
    shot = capture(page.as_uri(), width=800, height=600, wait=20.0)
    assert shot.errors == [], shot.errors
    assert any("Embedded data loaded" in line for line in shot.console), shot.console
    img = np.asarray(Image.open(io.BytesIO(shot.png)).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    hand = (b > r + 40) & (b > g + 20)  # the blue hand, shaded
    obj = (r > b + 60) & (g > b + 20)  # the cylinder's part colour (orange-yellow)
    touching = (g > r + 60) & (b > r + 60)  # touching links: cyan
    assert hand.mean() > 0.01 and obj.mean() > 0.002, (hand.mean(), obj.mean())
    assert touching.mean() > 0.001
    (tmp_path / "shot.png").write_bytes(shot.png)
    json.dumps(shot.console)
