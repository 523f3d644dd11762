"""Checks-before-work shared by the commands that read one grasps file: `view`, `replay`, `export-trajectory`.

A grasps file is a JSON list of DexGYSNet records (`generate` and the dataset write them); every record is
checked as `evaluate-grasps` checks it (`validate_record`, then `dexgys.sim.plausibility.implausible`). An
evaluation file is the list of rows `evaluate-grasps` writes. Every fault is an `InputError` naming the file, the record and the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dexgys.cli.checks import InputError, check_json_list
from dexgys.data.records import RecordError, validate_record
from dexgys.objects import ObjectError
from dexgys.objects.batch import load_checked
from dexgys.objects.loaders import read_meta
from dexgys.sim.plausibility import implausible


def read_grasps(
    path: Path, dof: int, hand: str, index: int | None = None
) -> tuple[list[tuple[int, Any]], list[tuple[int, str]]]:
    """The usable records of a grasps file as (index, Record), and (index, why) of the others.

    With `index` only that record is read; it must exist and be usable. InputError when none is usable.
    """
    raw = check_json_list(path, "grasp records")
    if index is not None and not 0 <= index < len(raw):
        raise InputError(f"--index {index}: {path} holds {len(raw)} record(s) (indices 0-{len(raw) - 1})")
    picked = [index] if index is not None else range(len(raw))
    good: list[tuple[int, Any]] = []
    bad: list[tuple[int, str]] = []
    for i in picked:
        try:
            rec = validate_record(raw[i], i, dof=dof, source=str(path), require_text=False)
        except RecordError as exc:
            bad.append((i, str(exc)))
            continue
        why = implausible(rec.dex_grasp)
        if why is not None:
            bad.append((i, f"{path}: record {i}: {why}"))
            continue
        good.append((i, rec))
    if not good:
        first = bad[0][1] if bad else "no record"
        what = f"record {index} of {path}" if index is not None else f"none of the {len(raw)} records of {path}"
        raise InputError(
            f"{what} can be used for hand {hand!r} ({first})"
            if index is None
            else f"{what} cannot be used for hand {hand!r}: {first}"
        )
    return good, bad


def read_evaluation(path: Path, grasps: Path) -> dict[int, dict[str, Any]]:
    """The rows of an `evaluate-grasps` results file by record index; InputError when it is not one."""
    rows = check_json_list(path, "evaluation rows")
    out: dict[int, dict[str, Any]] = {}
    for k, row in enumerate(rows):
        if not isinstance(row, dict) or not isinstance(row.get("index"), int) or "success" not in row:
            raise InputError(
                f"--eval {path}: row {k} is not an evaluate-grasps result (needs index and success); "
                f"write one with `dexgys evaluate-grasps {grasps}`"
            )
        out[row["index"]] = row
    return out


def load_grasp_object(objects_dir: Path, obj_id: str, repair: str = "auto") -> Any:
    """The object a record names, loaded and unit-checked; InputError naming it when it is missing or broken."""
    meta = read_meta(objects_dir)
    names = {rec["name"] for rec, _ in meta.values()}
    if obj_id not in meta and obj_id not in names:
        raise InputError(
            f"--objects {objects_dir}: object {obj_id!r} is not there (its metaV2/ lists {len(meta)} objects)"
        )
    try:
        asset = load_checked(objects_dir, obj_id, repair)
    except ObjectError as exc:
        raise InputError(f"--objects {objects_dir}: {exc}") from None
    except Exception as exc:  # a mesh no reader survives
        raise InputError(
            f"--objects {objects_dir}: object {obj_id!r} cannot be loaded ({type(exc).__name__}: {exc})"
        ) from None
    return asset
