"""Batch grasp evaluation across processes: grasps grouped by object, one model per (hand, object) per task."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dexgys.hands import load_hand
from dexgys.metrics import grasp_q1, max_penetration
from dexgys.objects import ObjectError, load_object
from dexgys.sim.config import load_sim_config
from dexgys.sim.protocols import check_protocol, make_simulator
from dexgys.sim.scene import SceneError

INVALID_RECORD = "invalid_record"
MISSING_OBJECT = "missing_object"
OBJECT_ERROR = "object_error"
ERROR = "error"


@dataclass
class GraspTask:
    """One grasp to evaluate: its position in the input, the object it grasps, and its pose (6 + J)."""

    index: int
    obj_id: str
    pose: list[float]


def failed_record(index: int, obj_id: str | None, reason: str, detail: str, protocol: str) -> dict[str, Any]:
    """A result row for a grasp that could not be simulated at all."""
    return {
        "index": index,
        "obj_id": obj_id,
        "success": False,
        "q1": 0.0,
        "max_penetration": None,
        "failure_reason": reason,
        "detail": detail,
        "protocol": protocol,
        "success_any": False,
        "success_all": False,
        "direction_success": {},
        "translation": {},
        "rotation": {},
        "contacts": [],
        "n_contacts": 0,
        "sim_penetration": None,
        "coupling_error": None,
    }


# ----- worker side -----------------------------------------------------------------------------------------
_HANDS: dict[str, Any] = {}


def _hand(name: str) -> Any:
    if name not in _HANDS:
        _HANDS[name] = load_hand(name)
    return _HANDS[name]


def _load(source: Any, obj_id: str) -> Any:
    """An object from a folder (OakInk layout), a mapping of ready assets, or an asset itself."""
    if isinstance(source, (str, Path)):
        return load_object(obj_id, root=source)
    if isinstance(source, dict):
        if obj_id not in source:
            raise ObjectError(f"object {obj_id!r} is not among the {len(source)} objects given")
        return source[obj_id]
    return source


_MISSING_HINTS = (
    "not in metaV2",
    "meta files",
    "no .obj/.ply mesh",
    "not among",
    "neither a mesh file",
    "no mesh file",
    "not an OakInk shape folder",
)


def _is_missing(message: str) -> bool:
    """Whether an ObjectError says the object or its mesh is absent (rather than broken)."""
    return any(h in message for h in _MISSING_HINTS)


# A step run on one object's grasps before they are simulated, in the worker: (hand, object asset, poses
# [M, 6 + J]) -> poses [M, 6 + J], e.g. `dexgys.inference.contact.SettleStep`. It must pickle (a top-level
# class instance), since it travels to the worker processes.
Prepare = Callable[[Any, Any, np.ndarray], np.ndarray]


def run_group(
    hand_name: str,
    source: Any,
    obj_id: str,
    tasks: Sequence[GraspTask],
    protocol: str,
    config_path: str | None,
    decomposition: str | None,
    metrics: bool,
    stop_early: bool = False,
    prepare: Prepare | None = None,
) -> list[dict[str, Any]]:
    """Simulate the grasps of one object; every failure becomes a record, none escapes.

    With `prepare`, each grasp is first replaced by its output (the row keeps the input as `input_pose`).
    """
    # One torch thread while the group runs (workers run side by side), then the caller's count again: with
    # one worker the group runs in the caller's process, whose later torch work must not change speed or bits.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _run_group(
            hand_name, source, obj_id, tasks, protocol, config_path, decomposition, metrics, stop_early, prepare
        )
    finally:
        torch.set_num_threads(threads)


def _run_group(
    hand_name: str,
    source: Any,
    obj_id: str,
    tasks: Sequence[GraspTask],
    protocol: str,
    config_path: str | None,
    decomposition: str | None,
    metrics: bool,
    stop_early: bool,
    prepare: Prepare | None,
) -> list[dict[str, Any]]:
    """run_group's body, at one torch thread."""
    cfg = load_sim_config(config_path)
    try:
        hand = _hand(hand_name)
        obj = _load(source, obj_id)
        sim = make_simulator(protocol, hand, obj, cfg, decomposition)
    except ObjectError as exc:
        reason = MISSING_OBJECT if _is_missing(str(exc)) else OBJECT_ERROR
        return [failed_record(t.index, obj_id, reason, str(exc), protocol) for t in tasks]
    except SceneError as exc:
        return [failed_record(t.index, obj_id, OBJECT_ERROR, str(exc), protocol) for t in tasks]
    except Exception as exc:  # anything else about this object fails its grasps only
        return [failed_record(t.index, obj_id, OBJECT_ERROR, f"{type(exc).__name__}: {exc}", protocol) for t in tasks]
    inputs = None
    if prepare is not None:
        inputs = [list(t.pose) for t in tasks]
        try:
            poses = np.asarray(prepare(hand, obj, np.asarray(inputs, dtype=float)), dtype=float)
            if poses.shape != (len(tasks), 6 + hand.dof):
                raise ValueError(f"returned shape {poses.shape}, expected {(len(tasks), 6 + hand.dof)}")
        except Exception as exc:  # the object's grasps fail, the batch goes on
            rows = [
                failed_record(
                    t.index, obj_id, ERROR, f"preparing the grasps failed: {type(exc).__name__}: {exc}", protocol
                )
                for t in tasks
            ]
            for row, pose in zip(rows, inputs):
                row["input_pose"] = pose
            return rows
        tasks = [GraspTask(t.index, t.obj_id, [float(x) for x in p]) for t, p in zip(tasks, poses)]
    out = []
    for t in tasks:
        try:
            res = sim.run(np.asarray(t.pose, dtype=float), stop_early).to_dict()
            # None until computed: a skipped metric (--no-metrics, invalid pose) must not read as Q1 = 0.
            row = {"index": t.index, "obj_id": obj_id, **res, "q1": None, "max_penetration": None}
        except Exception as exc:  # one bad grasp must never stop the batch
            row = failed_record(t.index, obj_id, ERROR, f"{type(exc).__name__}: {exc}", protocol)
            row["traceback"] = traceback.format_exc(limit=3)
            out.append(row)
            continue
        if metrics and row["failure_reason"] != "invalid_pose":
            try:
                batch_pose = torch.tensor([t.pose], dtype=hand.dtype)
                pen = max_penetration(hand, batch_pose, obj)
                row["max_penetration"] = float(pen[0])
                row["q1"] = float(grasp_q1(hand, batch_pose, obj, penetration=pen)[0])
            except Exception as exc:  # the simulation result stands; say why the metrics are missing
                row["metrics_error"] = f"{type(exc).__name__}: {exc}"
        out.append(row)
    if inputs is not None:  # one row per task, in task order
        for row, pose, t in zip(out, inputs, tasks):
            row["input_pose"], row["pose"] = pose, t.pose
    return out


# ----- parent side -----------------------------------------------------------------------------------------
def _chunks(tasks: Sequence[GraspTask], workers: int) -> list[tuple[str, list[GraspTask]]]:
    by_obj: dict[str, list[GraspTask]] = {}
    for t in tasks:
        by_obj.setdefault(t.obj_id, []).append(t)
    # Split big groups so that every worker has work even with few objects; each piece compiles its object once.
    target = max(1, math.ceil(len(tasks) / max(1, 2 * workers)))
    out: list[tuple[str, list[GraspTask]]] = []
    for obj_id, group in by_obj.items():
        n = max(1, math.ceil(len(group) / max(target, 8))) if workers > 1 else 1
        size = math.ceil(len(group) / n)
        out.extend((obj_id, group[i : i + size]) for i in range(0, len(group), size))
    return out


def _only(source: Any, obj_id: str) -> Any:
    """The part of a task source that one object's group needs."""
    return {obj_id: source[obj_id]} if isinstance(source, dict) and obj_id in source else source


def evaluate_tasks(
    hand_name: str,
    tasks: Sequence[GraspTask],
    source: Any,
    protocol: str = "dgb-fc",
    workers: int | None = None,
    config_path: str | Path | None = None,
    decomposition: str | None = None,
    metrics: bool = True,
    progress: Callable[[int], None] | None = None,
    stop_early: bool = False,
    prepare: Prepare | None = None,
    pool: Any | None = None,
) -> list[dict[str, Any]]:
    """Results for every task, in the order given; `source` is an objects folder, {obj_id: asset} or an asset.

    `pool`: a `dexgys.cluster.RayPool`; each object's grasps (split as for `workers` processes) run as one of
    its tasks instead of in local processes.

    `stop_early` ends each test once its verdict is known (`GraspSimulator.run`): for callers that need only it.
    `prepare` changes each object's grasps before the test (`run_group`); its rows then carry `pose` (what was
    tested) and `input_pose`.
    """
    check_protocol(protocol)
    workers = workers if workers is not None else (os.cpu_count() or 1)
    cfg = str(config_path) if config_path is not None else None
    pieces = _chunks(tasks, workers)
    results: dict[int, dict[str, Any]] = {}
    if pool is not None:
        jobs = [
            (
                hand_name,
                _only(source, obj_id),
                obj_id,
                group,
                protocol,
                cfg,
                decomposition,
                metrics,
                stop_early,
                prepare,
            )
            for obj_id, group in pieces
        ]
        for i, rows in pool.map_unordered(run_group, jobs):
            for row in rows:
                results[row["index"]] = row
            if progress:
                progress(len(pieces[i][1]))
    elif workers <= 1 or len(pieces) <= 1:
        for obj_id, group in pieces:
            for row in run_group(
                hand_name, source, obj_id, group, protocol, cfg, decomposition, metrics, stop_early, prepare
            ):
                results[row["index"]] = row
            if progress:
                progress(len(group))
    else:
        ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            # Each job gets only its own object: the whole {obj_id: asset} map would be pickled once per job.
            pending = {
                pool.submit(
                    run_group,
                    hand_name,
                    _only(source, obj_id),
                    obj_id,
                    group,
                    protocol,
                    cfg,
                    decomposition,
                    metrics,
                    stop_early,
                    prepare,
                ): (obj_id, group)
                for obj_id, group in pieces
            }
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    obj_id, group = pending.pop(fut)
                    try:
                        rows = fut.result()
                    except Exception as exc:  # a crashed worker fails its own grasps only
                        rows = [failed_record(t.index, obj_id, ERROR, f"worker failed: {exc}", protocol) for t in group]
                    for row in rows:
                        results[row["index"]] = row
                    if progress:
                        progress(len(group))
    return [results[t.index] for t in tasks]
