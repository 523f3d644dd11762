"""DexGYSNet records: read, validate and write the flat JSON records (one per grasp and guidance)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dexgys.atomic import write_json_atomic
from dexgys.errors import DexgysError

ACTIONS = {"0001": "use", "0002": "hold", "0003": "lift up", "0004": "hand over"}


class RecordError(DexgysError, ValueError):
    """A DexGYSNet record file or record is malformed; the message names the file, record index and field."""


@dataclass
class Record:
    """One DexGYSNet record: object, intent, guidance sentence and the grasp vector [t, axis-angle, q]."""

    cate_id: str
    obj_id: str
    action_id: str
    guidance: str
    dex_grasp: list[float]
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The record as DexGYSNet writes it (current spelling `guidance`), extra fields kept."""
        out = {
            "cate_id": self.cate_id,
            "obj_id": self.obj_id,
            "action_id": self.action_id,
            "guidance": self.guidance,
            "dex_grasp": [float(x) for x in self.dex_grasp],
        }
        out.update(self.extra)
        return out


def _where(source: str, index: int) -> str:
    return f"{source}: record {index}" if source else f"record {index}"


def validate_record(
    raw: Any, index: int = 0, dof: int | None = None, source: str = "", require_text: bool = True
) -> Record:
    """Check one raw record (dict) and return it as a Record; `dof` = hand joints J (dex_grasp has 6 + J)."""
    where = _where(source, index)
    if not isinstance(raw, dict):
        raise RecordError(f"{where}: expected a JSON object, got {type(raw).__name__}")
    raw = dict(raw)
    if "guidance" not in raw and "guidence" in raw:  # older DexGYSNet files misspell the key
        raw["guidance"] = raw.pop("guidence")
    out: dict[str, Any] = {}
    keys = ("cate_id", "obj_id", "action_id", "guidance") if require_text else ("obj_id",)
    for key in keys:
        if key not in raw:
            raise RecordError(f"{where}: missing field `{key}`")
        v = raw[key]
        if not isinstance(v, str) or (key != "guidance" and not v.strip()):
            raise RecordError(f"{where}: field `{key}` must be a non-empty string, got {v!r}")
        out[key] = v
    for key in ("cate_id", "action_id", "guidance"):
        if key not in out:
            v = raw.get(key, "")
            out[key] = v if isinstance(v, str) else str(v)
    if require_text and out["action_id"] not in ACTIONS:
        raise RecordError(f"{where}: field `action_id` must be one of {sorted(ACTIONS)}, got {out['action_id']!r}")
    if "dex_grasp" not in raw:
        raise RecordError(f"{where}: missing field `dex_grasp`")
    g = raw["dex_grasp"]
    if not isinstance(g, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in g):
        raise RecordError(f"{where}: field `dex_grasp` must be a list of numbers, got {str(g)[:80]}")
    if not all(math.isfinite(x) for x in g):
        raise RecordError(f"{where}: field `dex_grasp` holds non-finite values")
    if dof is not None and len(g) != 6 + dof:
        raise RecordError(
            f"{where}: field `dex_grasp` has {len(g)} numbers, expected {6 + dof} "
            f"(translation 3, axis-angle 3, {dof} joints)"
        )
    if len(g) < 7:
        raise RecordError(f"{where}: field `dex_grasp` has {len(g)} numbers, expected 6 + J")
    extra = {k: v for k, v in raw.items() if k not in ("cate_id", "obj_id", "action_id", "guidance", "dex_grasp")}
    return Record(out["cate_id"], out["obj_id"], out["action_id"], out["guidance"], [float(x) for x in g], extra)


def load_raw(path: str | Path) -> list[Any]:
    """The list of raw records in a JSON file (RecordError when the file is missing or not a JSON list)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise RecordError(f"{p}: no such file") from exc
    except UnicodeDecodeError as exc:
        raise RecordError(f"{p}: not UTF-8 text (byte {exc.start}): a JSON records file is UTF-8") from exc
    except OSError as exc:
        raise RecordError(f"{p}: cannot read ({exc})") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordError(f"{p}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})") from exc
    if not isinstance(data, list):
        raise RecordError(f"{p}: expected a JSON list of records, got {type(data).__name__}")
    return data


def read_records(path: str | Path, dof: int | None = None, require_text: bool = True) -> list[Record]:
    """Read and validate every record; the first bad one raises RecordError naming its index and field."""
    return [validate_record(r, i, dof, str(path), require_text) for i, r in enumerate(load_raw(path))]


def read_records_lenient(
    path: str | Path, dof: int | None = None, require_text: bool = False
) -> list[Record | RecordError]:
    """Read every record, keeping a RecordError in place of each bad one (batch tools report, then go on)."""
    out: list[Record | RecordError] = []
    for i, r in enumerate(load_raw(path)):
        try:
            out.append(validate_record(r, i, dof, str(path), require_text))
        except RecordError as exc:
            out.append(exc)
    return out


def atomic_write_json(path: str | Path, data: Any, indent: int | None = None) -> Path:
    """Write JSON to a temp file beside `path`, then os.replace it into place."""
    return write_json_atomic(path, data, indent=indent)


def write_records(path: str | Path, records: list[Record] | list[dict[str, Any]], indent: int | None = None) -> Path:
    """Write records (Record or dict, validated) as a DexGYSNet JSON list, atomically."""
    rows = []
    for i, r in enumerate(records):
        rec = r if isinstance(r, Record) else validate_record(r, i, source=str(path))
        rows.append(rec.to_dict())
    return atomic_write_json(path, rows, indent)
