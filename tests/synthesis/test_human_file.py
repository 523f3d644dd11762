"""The resumable human-grasp file: objects kept in the plan's order, resumed only under the same settings."""

from __future__ import annotations

import json

import pytest

from dexgys.synthesis.human import SynthesisConfig
from dexgys.synthesis.human_file import HUMAN_FORMAT, HumanFileError, HumanGraspFile, human_settings
from dexgys.synthesis.mano import ManoError
from dexgys.synthesis.pipeline import human_batch_with_mano, mano_missing

PLAN = [("a", "mug"), ("b", "mug"), ("c", "cup")]


def _settings(seed: int = 0) -> dict:
    return human_settings(2, seed, SynthesisConfig())


def test_objects_are_listed_in_the_plan_order_and_resumed(tmp_path):
    path = tmp_path / "h.json"
    f = HumanGraspFile(path, _settings())
    assert f.todo(PLAN) == PLAN
    f.save("c", [{"obj_id": "c", "k": 1}])
    f.save("a", [{"obj_id": "a", "k": 2}])
    doc = json.loads(path.read_text())
    assert doc["format"] == HUMAN_FORMAT and doc["done"] == ["a", "c"] and [g["k"] for g in doc["grasps"]] == [2, 1]
    again = HumanGraspFile(path, _settings())
    assert again.todo(PLAN) == [("b", "mug")] and again.done == ["a", "c"] and len(again.grasps) == 2


def test_other_settings_or_a_broken_file_are_not_resumed(tmp_path):
    path = tmp_path / "h.json"
    HumanGraspFile(path, _settings()).save("a", [])
    with pytest.raises(HumanFileError, match="exists with other settings") as err:
        HumanGraspFile(path, _settings(seed=1))
    assert err.value.reason == "settings"
    path.write_text("{bad")
    with pytest.raises(HumanFileError, match="not valid JSON") as err:
        HumanGraspFile(path, _settings())
    assert err.value.reason == "json"


def test_mano_parameter_records_need_a_model():
    recs = [
        {"obj_id": "a", "cate_id": "mug", "action_id": "0001", "hand_pose": [0.0] * 48},
        {"obj_id": "a", "cate_id": "mug", "action_id": "0001", "hand_pose": [0.0] * 48, "keypoints": []},
    ]
    assert mano_missing(recs) == [0]
    with pytest.raises(ManoError, match=r"h\.json: 1 record\(s\) \(first: record 0\) carry MANO parameters"):
        human_batch_with_mano(recs, "h.json")
