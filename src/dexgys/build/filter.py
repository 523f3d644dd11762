"""Filter a DexGYSNet-format dataset by simulation verdicts (`dexgys evaluate-grasps` rows) into a new folder.

The new folder keeps the other splits unchanged (copied byte for byte) and links the object folder, so a model
trained on it is tested on the same test split. Only records whose verdict is a success are kept; a record
without a verdict, or a verdict that names another object, is an error (the scores belong to another file).
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dexgys.atomic import write_bytes_atomic, write_json_atomic
from dexgys.data.dataset import EXTRAS_FILE, record_key, split_path
from dexgys.data.records import Record, RecordError, read_records

FILTER_SUMMARY = "filter_summary.json"


@dataclass(frozen=True)
class FilterResult:
    """What a filter kept: per filtered split, (kept, total)."""

    out: Path
    kept: dict[str, tuple[int, int]]


def _verdicts(scores: Path, records: list[Record]) -> list[bool]:
    """One success flag per record, from an evaluate-grasps results file (rows with `index`, `obj_id`, `success`)."""
    try:
        rows = json.loads(scores.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RecordError(f"{scores}: cannot read the scores ({exc})") from exc
    if not isinstance(rows, list):
        raise RecordError(
            f"{scores}: expected a list of result rows (dexgys evaluate-grasps --out), got {type(rows).__name__}"
        )
    flags: list[bool | None] = [None] * len(records)
    for n, row in enumerate(rows):
        if not isinstance(row, dict) or not {"index", "obj_id", "success"} <= set(row):
            raise RecordError(f"{scores}: row {n} lacks `index`, `obj_id` or `success`")
        i = row["index"]
        if not isinstance(i, int) or not 0 <= i < len(records):
            raise RecordError(f"{scores}: row {n}: index {i!r} is outside the {len(records)} records")
        if row["obj_id"] != records[i].obj_id:
            raise RecordError(
                f"{scores}: row {n}: record {i} is object {records[i].obj_id}, the row says "
                f"{row['obj_id']}: scores of another file?"
            )
        flags[i] = bool(row["success"])
    missing = [i for i, f in enumerate(flags) if f is None]
    if missing:
        raise RecordError(
            f"{scores}: no verdict for {len(missing)} of {len(records)} records (first: index {missing[0]})"
        )
    return [bool(f) for f in flags]


def _link_objects(src: Path, out: Path) -> None:
    objects = src / "objects"
    link = out / "objects"
    if not objects.is_dir() or link.exists() or link.is_symlink():
        return
    # A relative link keeps the pair of folders movable together.
    os.symlink(os.path.relpath(objects.resolve(), out.resolve()), link, target_is_directory=True)


def filter_dataset(src: str | Path, out: str | Path, scores: dict[str, str | Path], dof: int) -> FilterResult:
    """Write OUT: SRC with each split in `scores` reduced to its successful records, the rest unchanged."""
    src, out = Path(src), Path(out)
    if src.resolve() == out.resolve():
        raise RecordError(f"{out}: the output folder is the source folder")
    if (out / FILTER_SUMMARY).is_file() or (out.is_dir() and any(p.suffix == ".json" for p in out.iterdir())):
        raise RecordError(f"{out} already holds a dataset; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    kept: dict[str, tuple[int, int]] = {}
    for split in ("train", "test", "val"):
        try:
            path = split_path(src, split)
        except RecordError:
            if split in scores:
                raise
            continue
        extras_path = src / EXTRAS_FILE.format(split=split)
        if split not in scores:
            write_bytes_atomic(out / path.name, path.read_bytes())
            if extras_path.is_file():
                write_bytes_atomic(out / extras_path.name, extras_path.read_bytes())
            continue
        records = read_records(path, dof=dof)
        flags = _verdicts(Path(scores[split]), records)
        raw: list[Any] = json.loads(path.read_text())
        write_json_atomic(out / path.name, [r for r, ok in zip(raw, flags) if ok])
        if extras_path.is_file():
            extras = json.loads(extras_path.read_text())
            keys = [record_key(r) for r, ok in zip(records, flags) if ok]
            write_json_atomic(out / extras_path.name, {k: extras[k] for k in keys if k in extras}, indent=1)
        kept[split] = (sum(flags), len(flags))
    unknown = set(scores) - set(kept)
    if unknown:
        raise RecordError(f"{src}: no split {', '.join(sorted(unknown))} to filter")
    _link_objects(src, out)
    write_json_atomic(
        out / FILTER_SUMMARY,
        {
            "source": str(src),
            "scores": {s: str(p) for s, p in scores.items()},
            "kept": {s: {"kept": k, "of": n} for s, (k, n) in kept.items()},
        },
        indent=1,
    )
    if (src / "build_summary.json").is_file():
        shutil.copyfile(src / "build_summary.json", out / "source_build_summary.json")
    return FilterResult(out, kept)
