"""Fixtures of the viewer tests: the reference cylinder as a shape folder, and its reference grasps."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tests.sim.conftest import load_references, ref_objects  # noqa: F401


@pytest.fixture(scope="module")
def shapes(tmp_path_factory, ref_objects) -> Path:  # noqa: F811
    from dexgys.objects.io import write_dataset

    root = tmp_path_factory.mktemp("shapes")
    write_dataset([ref_objects["R_cylinder"]], root)
    return root


@pytest.fixture
def grasps_file(tmp_path: Path) -> Path:
    recs = [r for r in load_references("shadow") if r["obj_id"] == "R_cylinder"]
    path = tmp_path / "g.json"
    path.write_text(json.dumps(recs))
    return path


@pytest.fixture
def eval_file(tmp_path: Path) -> Path:
    path = tmp_path / "g.eval.json"
    path.write_text(
        json.dumps(
            [
                {
                    "index": 0,
                    "success": True,
                    "protocol": "dgb-fc",
                    "failure_reason": None,
                    "detail": "",
                    "contacts": ["robot0:palm", "robot0:ffdistal", "robot0:thdistal"],
                },
                {
                    "index": 1,
                    "success": False,
                    "protocol": "dgb-fc",
                    "failure_reason": "no_contact",
                    "detail": "object left the tolerance under the +x push (12.0 cm, 3.0 deg)",
                    "contacts": [],
                },
            ]
        )
    )
    return path
