"""``dexgys evaluate-grasps``: simulate DexGYSNet-format grasps and score them (success, Q1, penetration).

Before any simulation every record and every object it names is checked: a record that is malformed, belongs to
another hand, holds values no grasp has, or names an object that is missing, broken or in the wrong units is an
invalid input, not a failed grasp. Invalid inputs keep a row (failure_reason invalid_record / missing_object /
object_error) but are counted apart in the summary, and the command exits with 3 when there were any (2, before
any work, when no record is left to simulate).
"""

from __future__ import annotations

import os
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import click
from tqdm import tqdm

from dexgys.atomic import write_json_atomic
from dexgys.cli.checks import SEED, InputError, check_hand, check_json_list, check_output_file, check_shape_folder
from dexgys.cli.errors import SomeInputsInvalid
from dexgys.cli.options import (
    decomposition_option,
    hand_option,
    protocol_option,
    repair_option,
    shape_folder_option,
    sim_config_option,
)
from dexgys.cli.settle_options import parse_settle_set, settle_options
from dexgys.data.records import RecordError, validate_record
from dexgys.hands import load_hand
from dexgys.inference.contact import SettleStep
from dexgys.objects.batch import ObjectChecks, Refusal, check_objects, decompose_new
from dexgys.sim.config import SimConfig, load_sim_config
from dexgys.sim.plausibility import implausible, other_hands
from dexgys.sim.protocols import protocol_aggregate, protocol_decomposition
from dexgys.sim.runner import INVALID_RECORD, MISSING_OBJECT, OBJECT_ERROR, GraspTask, evaluate_tasks, failed_record
from dexgys.sim.summary import format_table, summarize

# Per-object lines are printed for a few objects; a dataset's hundreds get one summary line.
LIST_OBJECTS = 5

Rows = list[dict[str, Any] | None]
Causes = list[tuple[int, str]]  # (record index, why it is invalid)


def _hand_hint(lengths: Counter, hand: str) -> str:
    """'; 28 values are shadow grasps: pass --hand shadow' when every record has another hand's length."""
    others = other_hands(lengths, hand)
    if not others:
        return ""
    (length,) = lengths
    return f"; {length} values are {' or '.join(others)} grasps: pass --hand {others[0]}" + (
        f" (or {', '.join(others[1:])})" if len(others) > 1 else ""
    )


def _settle_step(settle: bool, settle_set: tuple[str, ...], seed: int) -> Any:
    """The SettleStep the workers run before each test (--settle / --settle-set), or None."""
    if not (settle or settle_set):
        return None
    try:
        return SettleStep(tuple(sorted(parse_settle_set(settle_set).items())), seed=seed)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--settle-set") from exc


def _read_records(
    grasps: Path, raw: list[Any], dof: int, hand: str, protocol: str
) -> tuple[Rows, Causes, list[tuple[int, Any]]]:
    """Every record checked: (rows with the invalid ones filled in, their causes, the valid (index, Record)).

    InputError when none is valid, with a hint when they all have another hand's length.
    """
    n = len(raw)
    rows: Rows = [None] * n
    causes: Causes = []
    lengths: Counter = Counter()
    valid: list[tuple[int, Any]] = []
    for i, r in enumerate(raw):
        try:
            rec = validate_record(r, i, dof=dof, source=str(grasps), require_text=False)
        except RecordError as exc:
            rows[i] = failed_record(
                i, r.get("obj_id") if isinstance(r, dict) else None, INVALID_RECORD, str(exc), protocol
            )
            causes.append((i, str(exc)))
            g = r.get("dex_grasp") if isinstance(r, dict) else None
            lengths[len(g) if isinstance(g, list) else -1] += 1
            continue
        why = implausible(rec.dex_grasp)
        if why is not None:
            msg = f"{grasps}: record {i}: {why}"
            rows[i] = failed_record(i, rec.obj_id, INVALID_RECORD, msg, protocol)
            causes.append((i, msg))
            continue
        valid.append((i, rec))
    if not valid:
        hint = _hand_hint(lengths, hand) if sum(lengths.values()) == n else ""
        raise InputError(f"none of the {n} records of {grasps} can be simulated (first: {causes[0][1]}){hint}")
    return rows, causes, valid


def _check_objects(objects_dir: Path, wanted: list[str], repair: str, keep: bool) -> ObjectChecks:
    """Every object the records name, checked with a progress bar; one line each (a few) or one for all."""
    bar = tqdm(
        total=len(wanted),
        desc="checking objects",
        unit="obj",
        file=sys.stderr,
        leave=False,
        disable=len(wanted) <= LIST_OBJECTS,
    )
    try:
        found = check_objects(objects_dir, wanted, repair, keep, progress=bar.update)
    finally:
        bar.close()
    if len(wanted) <= LIST_OBJECTS:
        for oid in wanted:
            if oid in found.info:
                size, done = found.info[oid]
                click.echo(f"object {size}; repair: {'; '.join(done) if done else 'none needed'}", err=True)
    else:
        repaired = [oid for oid, (_, done) in found.info.items() if done]
        first = f"{repaired[0]}: {'; '.join(found.info[repaired[0]][1])}" if repaired else "none"
        click.echo(
            f"checked {len(wanted)} objects: {len(found.info)} usable, {len(found.refused)} refused, "
            f"{len(repaired)} repaired on loading (first: {first})",
            err=True,
        )
    return found


def _decompose(
    objects_dir: Path, todo: list[str], repair: str, workers: int, assets: dict[str, Any]
) -> dict[str, Refusal]:
    """The CoACD pieces of the objects that have none cached yet, with a progress bar; the refused ones."""
    if not todo:
        return {}
    click.echo(
        f"decomposing {len(todo)} new object{'s' * (len(todo) != 1)} into convex pieces (CoACD, often "
        "a minute each; cached for the next run) ...",
        err=True,
    )
    with tqdm(total=len(todo), desc="decomposing", unit="obj", file=sys.stderr) as bar:
        return decompose_new(objects_dir, todo, repair, workers, assets, progress=bar.update)


def _tasks(
    grasps: Path, valid: list[tuple[int, Any]], refused: dict[str, Refusal], rows: Rows, causes: Causes, protocol: str
) -> list[GraspTask]:
    """The grasps to simulate; those of refused objects get their row and cause instead (InputError: none left)."""
    tasks = []
    for i, rec in valid:
        if rec.obj_id in refused:
            missing, why = refused[rec.obj_id]
            rows[i] = failed_record(i, rec.obj_id, MISSING_OBJECT if missing else OBJECT_ERROR, why, protocol)
            causes.append((i, f"{grasps}: record {i}: {why}"))
        else:
            tasks.append(GraspTask(i, rec.obj_id, rec.dex_grasp))
    if not tasks:
        raise InputError(
            f"none of the {len(rows)} records of {grasps} can be simulated: every object they name is "
            f"refused (first: {causes[-1][1] if causes else 'none'})"
        )
    return tasks


def _prepare_objects(
    grasps: Path,
    objects_dir: Path,
    valid: list[tuple[int, Any]],
    rows: Rows,
    causes: Causes,
    protocol: str,
    cfg: SimConfig,
    decomposition: str | None,
    repair: str,
    workers: int | None,
) -> tuple[list[GraspTask], Any]:
    """Check the records' objects and decompose the new ones: (the grasps to simulate, where the workers find
    the objects)."""
    wanted = sorted({rec.obj_id for _, rec in valid})
    # The workers load an object the way the check did when the repair is the default; another repair travels
    # with the objects themselves (they stay in memory then).
    keep = repair != "auto"
    found = _check_objects(objects_dir, wanted, repair, keep)
    refused = dict(found.refused)
    ncpu = workers if workers is not None else (os.cpu_count() or 1)
    if protocol_decomposition(protocol, cfg, decomposition) == "coacd":
        refused.update(_decompose(objects_dir, found.new, repair, ncpu, found.assets))
    return _tasks(grasps, valid, refused, rows, causes, protocol), found.assets if keep else objects_dir


@click.command("evaluate-grasps")
@click.argument("grasps", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@hand_option
@shape_folder_option
@protocol_option(
    "dgb-fc: DexGraspBench's evaluation; dgn-gravity6: DexGraspNet's validator; dexgys-fc / "
    "dexgys-gravity6: dexgys's own pregrasp/squeeze rule (docs/evaluation.md)"
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Per-grasp results JSON [default: GRASPS with suffix .eval.json].",
)
@click.option("--workers", type=click.IntRange(1, 512), default=None, help="Processes [default: all cores].")
@sim_config_option()
@decomposition_option("Object collision shape [default: the config's].")
@repair_option(
    "What loading may do to an object's mesh: auto fills holes (pymeshfix) and joins pieces, hull uses "
    "its convex hull, none refuses a mesh that needs repair."
)
@click.option("--no-metrics", is_flag=True, help="Skip Q1 and penetration (simulation only).")
@settle_options(
    "Settle each grasp onto its object first (the contact settling of generated grasps, "
    "dexgys.inference.contact) and test the settled grasp; rows keep the input as input_pose.",
    settle_set=True,
)
@click.option(
    "--settle-seed", type=SEED, default=0, show_default=True, help="Seed of the object samples the settling uses."
)
def evaluate_grasps(
    grasps: Path,
    hand: str,
    objects_dir: Path,
    protocol: str,
    out: Path | None,
    workers: int | None,
    config_path: Path | None,
    decomposition: str | None,
    repair: str,
    no_metrics: bool,
    settle: bool,
    settle_set: tuple[str, ...],
    settle_seed: int,
) -> None:
    """Simulate every grasp of GRASPS (DexGYSNet records) and report success, Q1 and penetration.

    Exit status: 0 when every record was simulated, 3 when some were invalid inputs (counted in the summary),
    2 when none could be simulated (nothing is written then).
    """
    # ---- inputs and outputs, before any work ----------------------------------------------------------------
    cfg = load_sim_config(config_path)  # a bad config fails here
    prepare = _settle_step(settle, settle_set, settle_seed)
    check_hand(hand)
    out = out or grasps.with_suffix(".eval.json")
    check_output_file(out, "--out", [("grasps file", grasps)], suffixes=(".json",))
    raw = check_json_list(grasps, "records")
    check_shape_folder(objects_dir)
    rows, causes, valid = _read_records(grasps, raw, load_hand(hand).dof, hand, protocol)
    tasks, source = _prepare_objects(
        grasps, objects_dir, valid, rows, causes, protocol, cfg, decomposition, repair, workers
    )

    # ---- the work -------------------------------------------------------------------------------------------
    desc = f"{protocol} {hand}" + (" settled" if prepare is not None else "")
    with tqdm(total=len(tasks), desc=desc, unit="grasp", file=sys.stderr) as bar:
        results = evaluate_tasks(
            hand,
            tasks,
            source,
            protocol,
            workers,
            config_path,
            decomposition,
            metrics=not no_metrics,
            progress=bar.update,
            prepare=prepare,
        )
    for row in results:
        rows[row["index"]] = row
    final = [r for r in rows if r is not None]
    write_json_atomic(out, final, indent=1)
    n, invalid = len(raw), len(raw) - len(tasks)
    click.echo(format_table(summarize(final, invalid), hand, protocol, protocol_aggregate(protocol, cfg)))
    click.echo(f"wrote {len(final)} results to {out}")
    if invalid:
        raise SomeInputsInvalid(invalid, n, "records", [c for _, c in sorted(causes)])
