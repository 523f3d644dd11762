"""Record files: atomic writes, captured-data input (keypoints only), clear errors."""

from __future__ import annotations

import json

import pytest
import torch

from dexgys.hands import load_hand
from dexgys.synthesis.records import RecordError, fit_human_pose, load_human_records, write_json_atomic


def test_atomic_write_and_roundtrip(tmp_path, human_grasps):
    path = write_json_atomic(tmp_path / "h.json", [g.to_record() for g in human_grasps])
    assert not list(tmp_path.glob(".h.json.*"))
    batch = load_human_records(path)
    assert batch.poses.shape == (len(human_grasps), 27)
    assert torch.allclose(batch.poses[0], torch.tensor(human_grasps[0].pose), atol=1e-5)


def test_keypoints_only_records_get_a_fitted_pose(tmp_path, human_grasps):
    human = load_hand("human")
    recs = [
        {"obj_id": "P040000", "cate_id": "trigger_sprayer", "action_id": "0003", "keypoints": g.keypoints}
        for g in human_grasps[:3]
    ]
    path = write_json_atomic(tmp_path / "captured.json", recs)
    batch = load_human_records(path, human=human)
    err = (human.keypoints(batch.poses) - batch.keypoints).norm(dim=-1)
    assert float(err.mean()) < 0.004


def test_fit_recovers_rotated_pose():
    human = load_hand("human")
    pose = human.open_pose(2)
    pose[:, 3:6] = torch.tensor([[0.3, -1.2, 0.5], [2.0, 0.1, -0.4]])
    pose[:, 0] = 0.1
    pose[:, 6 + human.joint_names.index("index_pip")] = 0.8
    fit = fit_human_pose(human, human.keypoints(pose))
    assert float((human.keypoints(fit) - human.keypoints(pose)).norm(dim=-1).max()) < 0.005


def test_bad_records_name_the_field(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps([{"obj_id": "x", "cate_id": "mug", "action_id": "0001", "keypoints": [[0, 0]]}]))
    with pytest.raises(RecordError, match=r"bad.json: record 0: field 'keypoints' has shape \(1, 2\)"):
        load_human_records(p)
    p.write_text(json.dumps([{"obj_id": "x"}]))
    with pytest.raises(RecordError, match="missing field 'cate_id'"):
        load_human_records(p)
