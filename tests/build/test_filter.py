"""dexgys.build.filter and `dexgys data filter`: keep the records a simulated test passed, nothing else changes."""

from __future__ import annotations

import json

import pytest
import torch

from dexgys.build.filter import filter_dataset
from dexgys.cli.main import main
from dexgys.data.dataset import record_key
from dexgys.data.records import RecordError, read_records, validate_record
from dexgys.hands import load_hand

DOF = 22


def _dataset(root, n_train=5, n_test=2):
    hand = load_hand("shadow")
    g = torch.Generator().manual_seed(0)
    root.mkdir()
    (root / "objects").mkdir()
    out = {}
    for split, n in (("train", n_train), ("test", n_test)):
        recs = [
            {
                "cate_id": "mug",
                "obj_id": f"{split}{i % 2}",
                "action_id": "0001",
                "guidance": f"To use a mug, hold it ({i}).",
                "dex_grasp": hand.random_pose(1, generator=g)[0].tolist(),
            }
            for i in range(n)
        ]
        (root / f"{split}.json").write_text(json.dumps(recs))
        extras = {record_key(validate_record(r)): {"hand": "shadow", "i": i} for i, r in enumerate(recs)}
        (root / f"{split}_extras.json").write_text(json.dumps(extras))
        out[split] = recs
    return out


def _scores(path, recs, passed):
    rows = [
        {"index": i, "obj_id": r["obj_id"], "success": i in passed, "protocol": "dexgys-fc"} for i, r in enumerate(recs)
    ]
    path.write_text(json.dumps(rows[::-1]))  # rows in any order: `index` says which record
    return path


def test_keeps_passing_records_and_copies_the_rest(tmp_path):
    recs = _dataset(tmp_path / "src")
    scores = _scores(tmp_path / "s.json", recs["train"], passed={1, 3, 4})
    res = filter_dataset(tmp_path / "src", tmp_path / "out", {"train": scores}, dof=DOF)
    assert res.kept == {"train": (3, 5)}
    kept = json.loads((tmp_path / "out" / "train.json").read_text())
    assert kept == [recs["train"][i] for i in (1, 3, 4)]
    extras = json.loads((tmp_path / "out" / "train_extras.json").read_text())
    assert sorted(e["i"] for e in extras.values()) == [1, 3, 4]
    assert set(extras) == {record_key(r) for r in read_records(tmp_path / "out" / "train.json", dof=DOF)}
    for name in ("test.json", "test_extras.json"):
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "src" / name).read_bytes()
    assert (tmp_path / "out" / "objects").resolve() == (tmp_path / "src" / "objects").resolve()
    summary = json.loads((tmp_path / "out" / "filter_summary.json").read_text())
    assert summary["kept"] == {"train": {"kept": 3, "of": 5}}


def test_scores_of_another_file_are_refused(tmp_path):
    recs = _dataset(tmp_path / "src")
    wrong = [dict(r, obj_id="other") for r in recs["train"]]
    with pytest.raises(RecordError, match=r"row \d+: record \d+ is object train\d, the row says other"):
        filter_dataset(tmp_path / "src", tmp_path / "a", {"train": _scores(tmp_path / "s.json", wrong, {0})}, dof=DOF)
    partial = tmp_path / "p.json"
    partial.write_text(json.dumps([{"index": 0, "obj_id": "train0", "success": True}]))
    with pytest.raises(RecordError, match="no verdict for 4 of 5 records"):
        filter_dataset(tmp_path / "src", tmp_path / "b", {"train": partial}, dof=DOF)
    doubled = _scores(tmp_path / "t.json", recs["train"] * 2, {0})
    with pytest.raises(RecordError, match="outside the 5 records"):
        filter_dataset(tmp_path / "src", tmp_path / "c", {"train": doubled}, dof=DOF)


def test_cli(tmp_path, capsys):
    recs = _dataset(tmp_path / "src")
    scores = _scores(tmp_path / "s.json", recs["train"], passed={0})
    args = ["data", "filter", str(tmp_path / "src"), "--scores", f"train={scores}", "--out", str(tmp_path / "out")]
    assert main(args) == 0
    assert "train: kept 1 of 5 records (20.0%)" in capsys.readouterr().out
    assert main(args) == 2  # never writes over a dataset
    assert "already holds a dataset" in capsys.readouterr().err
    assert main(["data", "filter", str(tmp_path / "src"), "--scores", "train", "--out", str(tmp_path / "o2")]) == 2
    assert "expected SPLIT=FILE" in capsys.readouterr().err
