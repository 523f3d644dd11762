"""DexGYSNet record reading, validation and atomic writing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dexgys.data.records import (
    Record,
    RecordError,
    read_records,
    read_records_lenient,
    validate_record,
    write_records,
)


def _raw(**over):
    r = {
        "cate_id": "mug",
        "obj_id": "P000000",
        "action_id": "0002",
        "guidance": "hold the mug by its body",
        "dex_grasp": [0.0] * 28,
    }
    r.update(over)
    return r


def test_roundtrip_and_extra_fields(tmp_path: Path) -> None:
    recs = [validate_record(_raw(), 0, dof=22), validate_record(_raw(obj_id="P000001", note="x"), 1, dof=22)]
    path = write_records(tmp_path / "a.json", recs)
    back = read_records(path, dof=22)
    assert [r.obj_id for r in back] == ["P000000", "P000001"]
    assert back[1].extra == {"note": "x"}
    assert isinstance(back[0], Record) and len(back[0].dex_grasp) == 28
    assert not list(tmp_path.glob(".*.tmp"))  # the temp file was moved into place


def test_old_spelling_of_guidance() -> None:
    raw = _raw()
    raw["guidence"] = raw.pop("guidance")
    assert validate_record(raw, 0).guidance == "hold the mug by its body"


@pytest.mark.parametrize(
    "over, field",
    [
        ({"obj_id": ""}, "obj_id"),
        ({"action_id": "0009"}, "action_id"),
        ({"dex_grasp": [0.0] * 27}, "dex_grasp"),
        ({"dex_grasp": [0.0] * 27 + ["a"]}, "dex_grasp"),
        ({"dex_grasp": [0.0] * 27 + [float("nan")]}, "dex_grasp"),
        ({"cate_id": 3}, "cate_id"),
    ],
)
def test_errors_name_index_and_field(over, field: str) -> None:
    with pytest.raises(RecordError, match=rf"record 5: .*`{field}`"):
        validate_record(_raw(**over), 5, dof=22, source="f.json")


def test_missing_field_and_non_object() -> None:
    raw = _raw()
    del raw["dex_grasp"]
    with pytest.raises(RecordError, match="record 2: missing field `dex_grasp`"):
        validate_record(raw, 2)
    with pytest.raises(RecordError, match="record 0: expected a JSON object"):
        validate_record([1, 2], 0)


def test_file_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("[{")
    with pytest.raises(RecordError, match="bad.json: not valid JSON"):
        read_records(bad)
    obj = tmp_path / "obj.json"
    obj.write_text("{}")
    with pytest.raises(RecordError, match="expected a JSON list"):
        read_records(obj)
    with pytest.raises(RecordError, match="no such file"):
        read_records(tmp_path / "missing.json")


def test_lenient_keeps_going(tmp_path: Path) -> None:
    path = tmp_path / "mixed.json"
    path.write_text(json.dumps([_raw(), {"obj_id": "P1"}, "junk", _raw(dex_grasp=[1.0] * 28)]))
    out = read_records_lenient(path, dof=22)
    assert [type(x).__name__ for x in out] == ["Record", "RecordError", "RecordError", "Record"]
    assert "record 1" in str(out[1]) and "dex_grasp" in str(out[1])
    with pytest.raises(RecordError, match="record 1"):
        read_records(path, dof=22)
