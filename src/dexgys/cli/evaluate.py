"""``dexgys evaluate-grasps``: simulate DexGYSNet-format grasps and score them (success, Q1, penetration).

Before any simulation every record and every object it names is checked: a record that is malformed, belongs to
another hand, holds values no grasp has, or names an object that is missing, broken or in the wrong units is an
invalid input, not a failed grasp. Invalid inputs keep a row (failure_reason invalid_record / missing_object /
object_error) but are counted apart in the summary, and the command exits with 3 when there were any (2, before
any work, when no record is left to simulate).
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import click

from dexgys.cli.checks import InputError, check_hand, check_json_list, check_output_file, check_shape_folder
from dexgys.cli.errors import SomeInputsInvalid
from dexgys.cli.settle_options import parse_settle_set, settle_set_option
from dexgys.sim.protocols import DEFAULT_PROTOCOL, PROTOCOLS

# Values no grasp of a hand-sized object has: a wrist this far away is a file in other units (mm), a joint
# beyond two turns is in degrees, and anything past MAX_VALUE is numeric junk that would blow up the simulator.
MAX_WRIST_DISTANCE = 10.0
MAX_JOINT = 2 * math.pi
MAX_VALUE = 1e3
# Per-object lines are printed for a few objects; a dataset's hundreds get one summary line.
LIST_OBJECTS = 5


def summarize(rows: list[dict[str, Any]], invalid: int = 0) -> dict[str, Any]:
    """Success rate, mean Q1, mean max penetration (cm) and failure counts of result rows.

    The two metrics are None when they were not computed (`--no-metrics`: no row has a penetration); among
    computed rows, one that could not be simulated (a bad record) counts as Q1 0. `invalid` of the rows are
    invalid inputs (not simulated); `simulated_success_rate` leaves them out.
    """
    n = len(rows)
    pens = [r["max_penetration"] for r in rows if r.get("max_penetration") is not None]
    reasons = Counter(r["failure_reason"] for r in rows if not r["success"])
    wins = sum(bool(r["success"]) for r in rows)
    simulated = n - invalid
    out = {
        "grasps": n,
        "invalid_inputs": invalid,
        "success_rate": wins / n if n else 0.0,
        "simulated_success_rate": wins / simulated if simulated > 0 else None,
        "mean_q1": sum(float(r.get("q1") or 0.0) for r in rows) / n if pens else None,
        "mean_max_penetration_cm": 100.0 * sum(pens) / len(pens) if pens else None,
        "failures": dict(sorted(reasons.items(), key=lambda kv: (-kv[1], str(kv[0])))),
    }
    if simulated > 0 and any("success_any" in r for r in rows):
        sim_rows = [r for r in rows if r.get("failure_reason") not in _INVALID_REASONS]
        out["success_any_rate"] = sum(bool(r.get("success_any")) for r in sim_rows) / max(1, len(sim_rows))
        out["success_all_rate"] = sum(bool(r.get("success_all")) for r in sim_rows) / max(1, len(sim_rows))
    return out


_INVALID_REASONS = ("invalid_record", "missing_object", "object_error")


def format_table(summary: dict[str, Any], hand: str, protocol: str, aggregate: str | None = None) -> str:
    """The summary as a small text table; `aggregate` ("any"/"all") says what a gravity6 success counts."""
    counted = {"any": " (any of six directions)", "all": " (all six directions)"}.get(aggregate or "", "")
    lines = [
        f"{'hand':<28}{hand}",
        f"{'protocol':<28}{protocol}",
        f"{'grasps':<28}{summary['grasps']}",
    ]
    invalid = int(summary.get("invalid_inputs") or 0)
    if invalid:
        lines.append(f"{'  invalid inputs':<28}{invalid} (not simulated; counted as failures below)")
    lines.append(f"{'success rate':<28}{100 * summary['success_rate']:.2f} %{counted}")
    if invalid and summary.get("simulated_success_rate") is not None:
        lines.append(f"{'  of the simulated':<28}{100 * summary['simulated_success_rate']:.2f} %")
    if aggregate and "success_any_rate" in summary:
        lines.append(f"{'  any of six directions':<28}{100 * summary['success_any_rate']:.2f} %")
        lines.append(f"{'  all six directions':<28}{100 * summary['success_all_rate']:.2f} %")
    q1, pen = summary["mean_q1"], summary["mean_max_penetration_cm"]
    lines.append(f"{'mean Q1':<28}" + (f"{q1:.4f}" if q1 is not None else "not computed"))
    lines.append(f"{'mean max penetration':<28}" + (f"{pen:.3f} cm" if pen is not None else "not computed"))
    for reason, count in summary["failures"].items():
        lines.append(f"{'  failed: ' + str(reason):<28}{count}")
    width = max(len(s) for s in lines)
    return "\n".join(["-" * width, *lines, "-" * width])


def implausible(pose: list[float]) -> str | None:
    """Why a dex_grasp [t, axis-angle, q] cannot be a grasp in SI units, or None when it can."""
    big = max(abs(x) for x in pose)
    if big > MAX_VALUE:
        return f"field `dex_grasp` holds a value of {big:.3g}; a grasp has metres and radians, far below that"
    wrist = math.sqrt(sum(x * x for x in pose[:3]))
    if wrist > MAX_WRIST_DISTANCE:
        return (f"field `dex_grasp` puts the wrist {wrist:.1f} m from the object; its translation is in metres "
                "(a file in millimetres?)")
    joint = max((abs(x) for x in pose[6:]), default=0.0)
    if joint > MAX_JOINT:
        return f"field `dex_grasp` has a joint angle of {joint:.3g}; joint angles are in radians (degrees?)"
    return None


def _hand_hint(lengths: Counter, hand: str) -> str:
    """'; 28 values are shadow grasps: pass --hand shadow' when every record has another hand's length."""
    from dexgys.hands import available_hands, load_hand

    if len(lengths) != 1:
        return ""
    (length,) = lengths
    others = [h for h in available_hands() if h not in (hand, "human") and 6 + load_hand(h).dof == length]
    if not others:
        return ""
    return f"; {length} values are {' or '.join(others)} grasps: pass --hand {others[0]}" + \
        (f" (or {', '.join(others[1:])})" if len(others) > 1 else "")


def _aggregate(protocol: str, cfg: Any) -> str | None:
    """What a success of a gravity6 protocol counts under `cfg` ("any" / "all"), else None."""
    if protocol == "dgn-gravity6":
        return cfg.dgn_gravity6.aggregate
    if protocol == "dexgys-gravity6":
        return cfg.dexgys_gravity6.aggregate
    return None


def _decomposition(protocol: str, cfg: Any, override: str | None) -> str:
    """The collision shape the protocol will build ("coacd" or "hull")."""
    if override is not None:
        return override
    if protocol == "dgb-fc":
        return cfg.dgb_fc.decomposition
    if protocol == "dgn-gravity6":
        return cfg.dgn_gravity6.decomposition
    return cfg.object.decomposition


def check_objects(objects_dir: Path, wanted: list[str], repair: str, keep: bool
                  ) -> tuple[dict[str, Any], dict[str, tuple[str, str]], dict[str, tuple[str, list[str]]], list[str]]:
    """Load and check every object the records name, one at a time.

    Returns ({obj_id: asset} when `keep`, else {}), {obj_id: (reason, why it is refused)}, {obj_id: (size line,
    repairs)} of the usable ones, and the usable ids whose CoACD pieces are not cached yet. Without `keep` no
    mesh stays in memory: the simulation's workers load their own objects, the same way.
    """
    from tqdm import tqdm

    from dexgys.objects import ObjectError, load_object
    from dexgys.objects.decompose import is_cached
    from dexgys.objects.loaders import read_meta, check_units

    meta = read_meta(objects_dir)
    names = {rec["name"]: k for k, (rec, _) in meta.items()}
    assets: dict[str, Any] = {}
    refused: dict[str, tuple[str, str]] = {}
    info: dict[str, tuple[str, list[str]]] = {}
    new: list[str] = []
    bar = tqdm(wanted, desc="checking objects", unit="obj", file=sys.stderr, leave=False,
               disable=len(wanted) <= LIST_OBJECTS)
    try:
        for oid in bar:
            if oid not in meta and oid not in names:
                refused[oid] = ("missing_object", f"object {oid!r} is not in {objects_dir} (its metaV2/ lists "
                                f"{len(meta)} objects)")
                continue
            try:
                asset = load_object(oid, root=objects_dir, repair=repair)
                check_units(asset.mesh, f"object {oid} ({asset.source})", asset.category)
            except ObjectError as exc:
                reason = "missing_object" if "no .obj/.ply mesh" in str(exc) else "object_error"
                refused[oid] = (reason, str(exc))
                continue
            except Exception as exc:  # a mesh no reader survives: the object is refused, the batch goes on
                refused[oid] = ("object_error", f"object {oid!r}: cannot be loaded ({type(exc).__name__}: {exc})")
                continue
            info[oid] = (asset.size_line(), list(asset.repairs))
            if not is_cached(asset.mesh):
                new.append(oid)
            if keep:
                assets[oid] = asset
    finally:
        bar.close()
    return assets, refused, info, new


def _decompose_one(objects_dir: str, oid: str, repair: str) -> None:
    """Load one object and compute its CoACD pieces into the disk cache (a worker's job: nothing comes back)."""
    from dexgys.objects import load_object

    load_object(oid, root=objects_dir, repair=repair).convex_parts()


def decompose_new(objects_dir: Path, todo: list[str], repair: str, workers: int,
                  assets: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """Compute (and cache) the CoACD pieces of objects that have none on disk yet, with a progress line; returns
    the objects CoACD failed on, as refusals."""
    from tqdm import tqdm

    refused: dict[str, tuple[str, str]] = {}
    if not todo:
        return refused
    click.echo(f"decomposing {len(todo)} new object{'s' * (len(todo) != 1)} into convex pieces (CoACD, often "
               "a minute each; cached for the next run) ...", err=True)

    def failed(oid: str, exc: Exception) -> None:
        refused[oid] = ("object_error", f"object {oid!r}: convex decomposition failed ({type(exc).__name__}: {exc})")

    with tqdm(total=len(todo), desc="decomposing", unit="obj", file=sys.stderr) as bar:
        if workers <= 1 or len(todo) == 1:
            for oid in todo:
                try:
                    if oid in assets:
                        assets[oid].convex_parts()
                    else:
                        _decompose_one(str(objects_dir), oid, repair)
                except Exception as exc:  # CoACD failing on one object refuses that object only
                    failed(oid, exc)
                bar.update(1)
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
            with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
                jobs = {pool.submit(_decompose_one, str(objects_dir), oid, repair): oid for oid in todo}
                for fut in as_completed(jobs):
                    try:
                        fut.result()
                    except Exception as exc:
                        failed(jobs[fut], exc)
                    bar.update(1)
    for oid in refused:
        assets.pop(oid, None)
    return refused


@click.command("evaluate-grasps")
@click.argument("grasps", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--hand", default="shadow", show_default=True, help="Hand the dex_grasp vectors belong to.")
@click.option("--objects", "objects_dir", type=click.Path(exists=True, file_okay=False, path_type=Path),
              required=True, help="OakInk-style shape folder holding the objects (metaV2/...).")
@click.option("--protocol", type=click.Choice(PROTOCOLS), default=DEFAULT_PROTOCOL, show_default=True,
              help="dgb-fc: DexGraspBench's evaluation; dgn-gravity6: DexGraspNet's validator; dexgys-fc / "
                   "dexgys-gravity6: dexgys's own pregrasp/squeeze rule (docs/evaluation.md)")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Per-grasp results JSON [default: GRASPS with suffix .eval.json].")
@click.option("--workers", type=click.IntRange(1, 512), default=None, help="Processes [default: all cores].")
@click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              default=None, help="Simulation config TOML [default: the packaged one].")
@click.option("--decomposition", type=click.Choice(["coacd", "hull"]), default=None,
              help="Object collision shape [default: the config's].")
@click.option("--repair", type=click.Choice(["auto", "hull", "none"]), default="auto", show_default=True,
              help="What loading may do to an object's mesh: auto fills holes (pymeshfix) and joins pieces, hull "
                   "uses its convex hull, none refuses a mesh that needs repair.")
@click.option("--no-metrics", is_flag=True, help="Skip Q1 and penetration (simulation only).")
@click.option("--settle", is_flag=True,
              help="Settle each grasp onto its object first (the contact settling of generated grasps, "
                   "dexgys.inference.contact) and test the settled grasp; rows keep the input as input_pose.")
@settle_set_option
@click.option("--settle-seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True,
              help="Seed of the object samples the settling uses.")
def evaluate_grasps(grasps: Path, hand: str, objects_dir: Path, protocol: str, out: Path | None,
                    workers: int | None, config_path: Path | None, decomposition: str | None, repair: str,
                    no_metrics: bool, settle: bool, settle_set: tuple[str, ...], settle_seed: int) -> None:
    """Simulate every grasp of GRASPS (DexGYSNet records) and report success, Q1 and penetration.

    Exit status: 0 when every record was simulated, 3 when some were invalid inputs (counted in the summary),
    2 when none could be simulated (nothing is written then).
    """
    import os

    from tqdm import tqdm

    from dexgys.data import RecordError
    from dexgys.data.records import validate_record
    from dexgys.hands import load_hand
    from dexgys.sim.config import load_sim_config
    from dexgys.sim.runner import INVALID_RECORD, GraspTask, evaluate_tasks, failed_record

    # ---- inputs and outputs, before any work ----------------------------------------------------------------
    cfg = load_sim_config(config_path)  # a bad config fails here
    prepare = None
    if settle or settle_set:
        from dexgys.inference.contact import SettleStep
        try:
            prepare = SettleStep(tuple(sorted(parse_settle_set(settle_set).items())), seed=settle_seed)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--settle-set") from exc
    check_hand(hand)
    out = out or grasps.with_suffix(".eval.json")
    check_output_file(out, "--out", [("grasps file", grasps)], suffixes=(".json",))
    raw = check_json_list(grasps, "records")
    check_shape_folder(objects_dir)
    model = load_hand(hand)

    n = len(raw)
    rows: list[dict[str, Any] | None] = [None] * n
    causes: list[tuple[int, str]] = []  # (record index, why it is invalid)
    lengths: Counter = Counter()
    valid: list[tuple[int, Any]] = []
    for i, r in enumerate(raw):
        try:
            rec = validate_record(r, i, dof=model.dof, source=str(grasps), require_text=False)
        except RecordError as exc:
            rows[i] = failed_record(i, r.get("obj_id") if isinstance(r, dict) else None, INVALID_RECORD, str(exc),
                                    protocol)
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

    wanted = sorted({rec.obj_id for _, rec in valid})
    # The workers load an object the way the check did when the repair is the default; another repair travels
    # with the objects themselves (they stay in memory then).
    keep = repair != "auto"
    assets, refused, info, new = check_objects(objects_dir, wanted, repair, keep)
    if len(wanted) <= LIST_OBJECTS:
        for oid in wanted:
            if oid in info:
                size, done = info[oid]
                click.echo(f"object {size}; repair: {'; '.join(done) if done else 'none needed'}", err=True)
    else:
        repaired = [oid for oid, (_, done) in info.items() if done]
        first = f"{repaired[0]}: {'; '.join(info[repaired[0]][1])}" if repaired else "none"
        click.echo(f"checked {len(wanted)} objects: {len(info)} usable, {len(refused)} refused, {len(repaired)} "
                   f"repaired on loading (first: {first})", err=True)
    ncpu = workers if workers is not None else (os.cpu_count() or 1)
    if _decomposition(protocol, cfg, decomposition) == "coacd":
        refused.update(decompose_new(objects_dir, new, repair, ncpu, assets))
    tasks = []
    for i, rec in valid:
        if rec.obj_id in refused:
            reason, why = refused[rec.obj_id]
            rows[i] = failed_record(i, rec.obj_id, reason, why, protocol)
            causes.append((i, f"{grasps}: record {i}: {why}"))
        else:
            tasks.append(GraspTask(i, rec.obj_id, rec.dex_grasp))
    if not tasks:
        raise InputError(f"none of the {n} records of {grasps} can be simulated: every object they name is "
                         f"refused (first: {causes[-1][1] if causes else 'none'})")

    # ---- the work -------------------------------------------------------------------------------------------
    desc = f"{protocol} {hand}" + (" settled" if prepare is not None else "")
    with tqdm(total=len(tasks), desc=desc, unit="grasp", file=sys.stderr) as bar:
        results = evaluate_tasks(hand, tasks, assets if keep else objects_dir, protocol, workers, config_path,
                                 decomposition, metrics=not no_metrics, progress=bar.update, prepare=prepare)
    for row in results:
        rows[row["index"]] = row
    final = [r for r in rows if r is not None]
    from dexgys.data import atomic_write_json

    atomic_write_json(out, final, indent=1)
    invalid = n - len(tasks)
    click.echo(format_table(summarize(final, invalid), hand, protocol, _aggregate(protocol, cfg)))
    click.echo(f"wrote {len(final)} results to {out}")
    if invalid:
        raise SomeInputsInvalid(invalid, n, "records", [c for _, c in sorted(causes)])
